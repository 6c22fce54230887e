// btcpp_harness: loads a behaviour tree that skilang exported (BehaviorTree.CPP v4 XML) into the
// real BehaviorTree.CPP, registers a generic node class for every node model of its
// <TreeNodesModel>, builds the tree (BT.CPP checks the ports and their types), ticks it with
// scripted skill outcomes and prints, as JSON, what ran and what each node read.
//
//   btcpp_harness TREE.xml [SCRIPT.json]
//
// SCRIPT (every field optional):
//   {"world": ["at(arm, home)", ...],        initial world model: ground atoms, closed world
//    "outcomes": ["SUCCESS", "FAILURE"],     what the k-th skill execution returns (SUCCESS
//                                            after the list ends)
//    "observations": {"step2_run": {"inserted(peg, box)": false}},
//                                            what a skill node observes of a postcondition
//                                            (unlisted: it cannot tell, the check trusts it)
//    "blackboard": {"peg_insertion.force": -3.0}}
//                                            entries set after the tree is built, with the
//                                            type the ports declared
//
// The world-model leaves are evaluated, with the semantics of skilang/bt/world_behaviours.py:
// CheckConditions(role=pre) checks its conditions against the world model,
// CheckConditions(role=post) asks the observer's scripted observations, ApplyEffects deletes,
// then adds. Every other node model is a scripted skill that reads all of its ports.
//
// Output (stdout): {"tree", "nodes", "models", "status", "ticks", "trace", "world"}; "trace"
// lists every leaf tick in order. Exit 1 with "error: ..." on stderr when BT.CPP refuses the
// document or a tick fails, 2 on bad usage.
#include <algorithm>
#include <cctype>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "behaviortree_cpp/bt_factory.h"
#include "behaviortree_cpp/contrib/json.hpp"

// Built as a subproject, BT.CPP's version string is the top project's (empty).
#ifdef BTCPP_LIBRARY_VERSION
static_assert(BTCPP_LIBRARY_VERSION[0] == '\0' ||
                  (BTCPP_LIBRARY_VERSION[0] == '4' && BTCPP_LIBRARY_VERSION[1] == '.'),
              "the harness is written for BehaviorTree.CPP 4");
#endif

using Json = nlohmann::ordered_json;

namespace
{
const char* const kCheckId = "CheckConditions";
const char* const kEffectsId = "ApplyEffects";
const char* const kSeparator = "; ";

// The port types the harness can declare: the C++ names BT.CPP itself writes into a
// <TreeNodesModel> (writeTreeNodesModelXML); a port without `type` is a string.
enum class PortType
{
  Real,
  Int,
  Bool,
  String
};

PortType parsePortType(const std::string& id, const std::string& port, const char* type)
{
  const std::string t = type == nullptr ? "std::string" : type;
  if(t == "double")
    return PortType::Real;
  if(t == "int")
    return PortType::Int;
  if(t == "bool")
    return PortType::Bool;
  if(t == "std::string" || t == "string")
    return PortType::String;
  throw BT::RuntimeError("node model ", id, ": port ", port, " has type '", t,
                         "' (the harness knows double, int, bool, std::string)");
}

const char* typeName(PortType type)
{
  switch(type)
  {
    case PortType::Real:
      return "double";
    case PortType::Int:
      return "int";
    case PortType::Bool:
      return "bool";
    case PortType::String:
      break;
  }
  return "std::string";
}

struct PortModel
{
  std::string name;
  PortType type;
  std::string description;
};

struct NodeModel
{
  std::string category;  // Action, Condition
  std::string id;
  std::vector<PortModel> ports;
};

// Everything the scripted nodes share while the tree ticks.
struct Context
{
  std::set<std::string> world;
  std::vector<std::string> outcomes;
  Json observations = Json::object();
  size_t skill_runs = 0;
  Json trace = Json::array();
};

std::vector<std::string> splitList(const std::string& text)
{
  std::vector<std::string> out;
  if(text.empty())
    return out;
  size_t start = 0;
  while(true)
  {
    const size_t at = text.find(kSeparator, start);
    out.push_back(text.substr(start, at - start));
    if(at == std::string::npos)
      break;
    start = at + std::string(kSeparator).size();
  }
  return out;
}

// A ground condition as skilang writes it (model.Condition.text): `p(a, b)`, `not p(a, b)`,
// `a == b`, `a != b`; closed world, so `not p(a)` holds iff `p(a)` is absent.
bool holds(const std::set<std::string>& world, const std::string& condition)
{
  for(const auto* op : { " == ", " != " })
  {
    const size_t at = condition.find(op);
    if(at != std::string::npos && condition.find('(') == std::string::npos)
    {
      const bool same = condition.substr(0, at) == condition.substr(at + 4);
      return std::string(op) == " == " ? same : !same;
    }
  }
  if(condition.rfind("not ", 0) == 0)
    return world.count(condition.substr(4)) == 0;
  return world.count(condition) != 0;
}

Json readPort(const BT::TreeNode& node, const PortModel& port)
{
  auto fail = [&](const std::string& why) -> Json {
    throw BT::RuntimeError("node ", node.name(), ": port ", port.name, ": ", why);
  };
  switch(port.type)
  {
    case PortType::Real:
      if(auto v = node.getInput<double>(port.name))
        return v.value();
      else
        return fail(v.error());
    case PortType::Int:
      if(auto v = node.getInput<int>(port.name))
        return v.value();
      else
        return fail(v.error());
    case PortType::Bool:
      if(auto v = node.getInput<bool>(port.name))
        return v.value();
      else
        return fail(v.error());
    case PortType::String:
      break;
  }
  if(auto v = node.getInput<std::string>(port.name))
    return v.value();
  else
    return fail(v.error());
}

// The ports a node instance was given in the XML (or by a model default), read with their
// declared types, in model order.
Json readPorts(const BT::TreeNode& node, const NodeModel& model)
{
  Json ports = Json::object();
  for(const auto& port : model.ports)
  {
    if(node.config().input_ports.count(port.name) != 0)
      ports[port.name] = readPort(node, port);
  }
  return ports;
}

const char* statusName(BT::NodeStatus status)
{
  return status == BT::NodeStatus::SUCCESS ? "SUCCESS" : "FAILURE";
}

class ScriptedSkill : public BT::SyncActionNode
{
public:
  ScriptedSkill(const std::string& name, const BT::NodeConfig& config, const NodeModel& model,
                Context& context)
    : BT::SyncActionNode(name, config), model_(model), context_(context)
  {}

  BT::NodeStatus tick() override
  {
    Json entry = { { "node", name() }, { "id", model_.id }, { "kind", "skill" } };
    entry["ports"] = readPorts(*this, model_);
    const size_t k = context_.skill_runs++;
    const std::string outcome =
        k < context_.outcomes.size() ? context_.outcomes[k] : std::string("SUCCESS");
    if(outcome != "SUCCESS" && outcome != "FAILURE")
      throw BT::RuntimeError("script: outcome ", std::to_string(k + 1), " is '", outcome,
                             "' (SUCCESS or FAILURE)");
    const auto status = outcome == "SUCCESS" ? BT::NodeStatus::SUCCESS : BT::NodeStatus::FAILURE;
    entry["status"] = statusName(status);
    context_.trace.push_back(entry);
    return status;
  }

private:
  const NodeModel& model_;
  Context& context_;
};

class CheckConditions : public BT::ConditionNode
{
public:
  CheckConditions(const std::string& name, const BT::NodeConfig& config,
                  const NodeModel& model, Context& context)
    : BT::ConditionNode(name, config), model_(model), context_(context)
  {}

  BT::NodeStatus tick() override
  {
    const Json ports = readPorts(*this, model_);
    const std::string role = ports.value("role", "");
    const auto conditions = splitList(ports.value("conditions", ""));
    Json violated = Json::array();
    Json trusted = Json::array();
    if(role == "pre")
    {
      for(const auto& c : conditions)
        if(!holds(context_.world, c))
          violated.push_back(c);
    }
    else if(role == "post")
    {
      const std::string observer = ports.value("observer", "");
      const Json seen = context_.observations.value(observer, Json::object());
      for(const auto& c : conditions)
      {
        if(!seen.contains(c))
          trusted.push_back(c);
        else if(!seen[c].get<bool>())
          violated.push_back(c);
      }
    }
    else
    {
      throw BT::RuntimeError("node ", name(), ": role is '", role, "' (pre or post)");
    }
    const auto status = violated.empty() ? BT::NodeStatus::SUCCESS : BT::NodeStatus::FAILURE;
    context_.trace.push_back({ { "node", name() },
                               { "id", model_.id },
                               { "kind", "check" },
                               { "role", role },
                               { "status", statusName(status) },
                               { "violated", violated },
                               { "trusted", trusted } });
    return status;
  }

private:
  const NodeModel& model_;
  Context& context_;
};

class ApplyEffects : public BT::SyncActionNode
{
public:
  ApplyEffects(const std::string& name, const BT::NodeConfig& config, const NodeModel& model,
               Context& context)
    : BT::SyncActionNode(name, config), model_(model), context_(context)
  {}

  BT::NodeStatus tick() override
  {
    const Json ports = readPorts(*this, model_);
    // PDDL order: an atom both deleted and added ends up true.
    for(const auto& atom : splitList(ports.value("delete", "")))
      context_.world.erase(atom);
    for(const auto& atom : splitList(ports.value("add", "")))
      context_.world.insert(atom);
    context_.trace.push_back({ { "node", name() },
                               { "id", model_.id },
                               { "kind", "effects" },
                               { "status", "SUCCESS" } });
    return BT::NodeStatus::SUCCESS;
  }

private:
  const NodeModel& model_;
  Context& context_;
};

std::string readFile(const std::string& path)
{
  std::ifstream in(path, std::ios::binary);
  if(!in)
    throw BT::RuntimeError("cannot read ", path);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// A reader of the XML tags, just enough for the <TreeNodesModel> that skilang writes (elements,
// attributes, character references, comments, the declaration). The harness does not link an
// XML library: an installed BT.CPP may carry its own tinyxml2 (the vendored one, exported from
// its shared library), which a second copy with other headers would clash with. BT.CPP parses
// the whole document itself when it builds the tree.
struct Tag
{
  std::string name;
  std::map<std::string, std::string> attributes;
  bool closing = false;       // </name>
  bool self_closing = false;  // <name/>
  int line = 1;
  std::string text_before;  // character data between the previous tag and this one
};

class TagReader
{
public:
  explicit TagReader(const std::string& xml) : xml_(xml)
  {}

  bool next(Tag& tag)
  {
    tag = Tag();
    while(true)
    {
      const size_t lt = xml_.find('<', pos_);
      if(lt == std::string::npos)
        return false;
      tag.text_before += decode(xml_.substr(pos_, lt - pos_));
      advance(lt);
      if(xml_.compare(pos_, 4, "<!--") == 0)
      {
        advance(expect("-->", pos_) + 3);
        continue;
      }
      if(xml_.compare(pos_, 2, "<?") == 0)
      {
        advance(expect("?>", pos_) + 2);
        continue;
      }
      break;
    }
    tag.line = line_;
    const size_t gt = expect(">", pos_);
    std::string body = xml_.substr(pos_ + 1, gt - pos_ - 1);
    advance(gt + 1);
    if(!body.empty() && body.front() == '/')
    {
      tag.closing = true;
      body.erase(0, 1);
    }
    if(!body.empty() && body.back() == '/')
    {
      tag.self_closing = true;
      body.pop_back();
    }
    size_t i = 0;
    auto skipSpace = [&] {
      while(i < body.size() && std::isspace(static_cast<unsigned char>(body[i])))
        ++i;
    };
    auto word = [&] {
      const size_t from = i;
      while(i < body.size() && !std::isspace(static_cast<unsigned char>(body[i])) &&
            body[i] != '=')
        ++i;
      return body.substr(from, i - from);
    };
    tag.name = word();
    while(skipSpace(), i < body.size())
    {
      const std::string key = word();
      skipSpace();
      if(i >= body.size() || body[i] != '=')
        throw error("attribute '" + key + "' of <" + tag.name + "> has no value");
      ++i;
      skipSpace();
      const char quote = i < body.size() ? body[i] : '\0';
      const size_t close = quote == '"' || quote == '\'' ? body.find(quote, i + 1) : std::string::npos;
      if(close == std::string::npos)
        throw error("attribute '" + key + "' of <" + tag.name + "> is not quoted");
      tag.attributes[key] = decode(body.substr(i + 1, close - i - 1));
      i = close + 1;
    }
    return true;
  }

  BT::RuntimeError error(const std::string& what) const
  {
    return BT::RuntimeError("<TreeNodesModel> line ", std::to_string(line_), ": ", what);
  }

private:
  size_t expect(const char* what, size_t from) const
  {
    const size_t at = xml_.find(what, from);
    if(at == std::string::npos)
      throw error(std::string("no '") + what + "' closes this markup");
    return at;
  }

  void advance(size_t to)
  {
    line_ += static_cast<int>(std::count(xml_.begin() + pos_, xml_.begin() + to, '\n'));
    pos_ = to;
  }

  static void appendUtf8(std::string& out, unsigned long code)
  {
    if(code < 0x80)
      out += static_cast<char>(code);
    else if(code < 0x800)
    {
      out += static_cast<char>(0xC0 | (code >> 6));
      out += static_cast<char>(0x80 | (code & 0x3F));
    }
    else if(code < 0x10000)
    {
      out += static_cast<char>(0xE0 | (code >> 12));
      out += static_cast<char>(0x80 | ((code >> 6) & 0x3F));
      out += static_cast<char>(0x80 | (code & 0x3F));
    }
    else
    {
      out += static_cast<char>(0xF0 | (code >> 18));
      out += static_cast<char>(0x80 | ((code >> 12) & 0x3F));
      out += static_cast<char>(0x80 | ((code >> 6) & 0x3F));
      out += static_cast<char>(0x80 | (code & 0x3F));
    }
  }

  std::string decode(const std::string& raw) const
  {
    static const std::map<std::string, char> named = {
      { "lt", '<' }, { "gt", '>' }, { "amp", '&' }, { "quot", '"' }, { "apos", '\'' }
    };
    std::string out;
    for(size_t i = 0; i < raw.size(); ++i)
    {
      if(raw[i] != '&')
      {
        out += raw[i];
        continue;
      }
      const size_t semi = raw.find(';', i);
      if(semi == std::string::npos)
        throw error("an '&' that starts no reference");
      const std::string ref = raw.substr(i + 1, semi - i - 1);
      if(!ref.empty() && ref[0] == '#')
      {
        const bool hex = ref.size() > 1 && (ref[1] == 'x' || ref[1] == 'X');
        appendUtf8(out, std::stoul(ref.substr(hex ? 2 : 1), nullptr, hex ? 16 : 10));
      }
      else if(auto it = named.find(ref); it != named.end())
        out += it->second;
      else
        throw error("unknown reference &" + ref + ";");
      i = semi;
    }
    return out;
  }

  const std::string& xml_;
  size_t pos_ = 0;
  int line_ = 1;
};

// The node models of the document's <TreeNodesModel> (BT.CPP itself reads only the SubTree
// models from it: the node classes are the program's, here generic ones).
std::vector<NodeModel> readModels(const std::string& xml)
{
  TagReader reader(xml);
  Tag tag;
  while(reader.next(tag) && !(tag.name == "TreeNodesModel" && !tag.closing))
  {
  }
  if(tag.name != "TreeNodesModel")
    throw BT::RuntimeError("the document has no <TreeNodesModel>");
  std::vector<NodeModel> out;
  if(tag.self_closing)
    return out;
  while(reader.next(tag) && !(tag.closing && tag.name == "TreeNodesModel"))
  {
    if(tag.closing)
      throw reader.error("</" + tag.name + "> closes nothing here");
    NodeModel model;
    model.category = tag.name;
    if(tag.attributes.count("ID") == 0)
      throw reader.error("a model without ID");
    model.id = tag.attributes["ID"];
    if(model.category != "Action" && model.category != "Condition")
      throw BT::RuntimeError("node model ", model.id, ": category ", model.category,
                             " (the harness knows Action and Condition)");
    while(!tag.self_closing && reader.next(tag) && !tag.closing)
    {
      if(tag.name != "input_port")
        throw BT::RuntimeError("node model ", model.id, ": <", tag.name,
                               "> (skilang's leaves only have input ports)");
      if(tag.attributes.count("name") == 0)
        throw BT::RuntimeError("node model ", model.id, ": a port without name");
      const std::string name = tag.attributes["name"];
      const auto type = tag.attributes.count("type") ? tag.attributes["type"].c_str() : nullptr;
      PortModel port{ name, parsePortType(model.id, name, type), "" };
      if(!tag.self_closing)
      {
        if(!reader.next(tag) || !tag.closing || tag.name != "input_port")
          throw reader.error("<input_port name=\"" + name + "\"> is not closed");
        port.description = tag.text_before;
      }
      model.ports.push_back(std::move(port));
      tag.self_closing = false;
    }
    out.push_back(std::move(model));
  }
  return out;
}

BT::PortsList portsOf(const NodeModel& model)
{
  BT::PortsList ports;
  for(const auto& p : model.ports)
  {
    switch(p.type)
    {
      case PortType::Real:
        ports.insert(BT::InputPort<double>(p.name, p.description));
        break;
      case PortType::Int:
        ports.insert(BT::InputPort<int>(p.name, p.description));
        break;
      case PortType::Bool:
        ports.insert(BT::InputPort<bool>(p.name, p.description));
        break;
      case PortType::String:
        ports.insert(BT::InputPort<std::string>(p.name, p.description));
        break;
    }
  }
  return ports;
}

void registerModel(BT::BehaviorTreeFactory& factory, const NodeModel& model, Context& context)
{
  BT::TreeNodeManifest manifest;
  manifest.type = model.category == "Condition" ? BT::NodeType::CONDITION : BT::NodeType::ACTION;
  manifest.registration_ID = model.id;
  manifest.ports = portsOf(model);
  BT::NodeBuilder builder;
  if(model.id == kCheckId)
  {
    builder = [&model, &context](const std::string& name, const BT::NodeConfig& config) {
      return std::make_unique<CheckConditions>(name, config, model, context);
    };
  }
  else if(model.id == kEffectsId)
  {
    builder = [&model, &context](const std::string& name, const BT::NodeConfig& config) {
      return std::make_unique<ApplyEffects>(name, config, model, context);
    };
  }
  else
  {
    builder = [&model, &context](const std::string& name, const BT::NodeConfig& config) {
      return std::make_unique<ScriptedSkill>(name, config, model, context);
    };
  }
  factory.registerBuilder(manifest, builder);
}

// Sets a blackboard entry with the type the tree's ports gave it (BT.CPP refuses to change
// an entry's type), or the JSON value's own type when no port uses the key.
void setEntry(BT::Blackboard& bb, const std::string& key, const Json& value)
{
  const auto* info = bb.entryInfo(key);
  const auto type = info == nullptr ? std::type_index(typeid(void)) : info->type();
  if(type == typeid(double) || (type == typeid(void) && value.is_number_float()))
    bb.set(key, value.get<double>());
  else if(type == typeid(int) || (type == typeid(void) && value.is_number_integer()))
    bb.set(key, value.get<int>());
  else if(type == typeid(bool) || (type == typeid(void) && value.is_boolean()))
    bb.set(key, value.get<bool>());
  else
    bb.set(key, value.is_string() ? value.get<std::string>() : value.dump());
}

int run(const std::string& xml_path, const std::string& script_path)
{
  const std::string xml = readFile(xml_path);
  const Json script = script_path.empty() ? Json::object() : Json::parse(readFile(script_path));

  Context context;
  for(const auto& atom : script.value("world", Json::array()))
    context.world.insert(atom.get<std::string>());
  for(const auto& outcome : script.value("outcomes", Json::array()))
    context.outcomes.push_back(outcome.get<std::string>());
  context.observations = script.value("observations", Json::object());

  const auto models = readModels(xml);
  BT::BehaviorTreeFactory factory;
  Json registered = Json::object();
  for(const auto& model : models)
  {
    registerModel(factory, model, context);
    Json ports = Json::object();
    for(const auto& p : model.ports)
      ports[p.name] = typeName(p.type);
    registered[model.id] = { { "category", model.category }, { "ports", ports } };
  }

  auto blackboard = BT::Blackboard::create();
  BT::Tree tree = factory.createTreeFromText(xml, blackboard);
  const Json entries = script.value("blackboard", Json::object());
  for(const auto& [key, value] : entries.items())
    setEntry(*blackboard, key, value);

  size_t nodes = 0;
  tree.applyVisitor([&nodes](const BT::TreeNode*) { ++nodes; });

  int ticks = 0;
  BT::NodeStatus status = BT::NodeStatus::RUNNING;
  while(status == BT::NodeStatus::RUNNING && ticks < 10000)
  {
    status = tree.tickOnce();
    ++ticks;
  }

  Json out = Json::object();
  out["tree"] = tree.subtrees.front()->tree_ID;
  out["nodes"] = nodes;
  out["models"] = registered;
  out["status"] = BT::toStr(status);
  out["ticks"] = ticks;
  out["trace"] = context.trace;
  out["world"] = Json(std::vector<std::string>(context.world.begin(), context.world.end()));
  std::cout << out.dump(2) << std::endl;
  return status == BT::NodeStatus::RUNNING ? 1 : 0;
}

}  // namespace

int main(int argc, char** argv)
{
  if(argc < 2 || argc > 3)
  {
    std::cerr << "usage: btcpp_harness TREE.xml [SCRIPT.json]" << std::endl;
    return 2;
  }
  try
  {
    return run(argv[1], argc == 3 ? argv[2] : "");
  }
  catch(const std::exception& ex)
  {
    std::string message = ex.what();
    std::replace(message.begin(), message.end(), '\n', ' ');
    std::cerr << "error: " << message << std::endl;
    return 1;
  }
}
