"""The catalogue of diagnostic codes. Each code has one meaning; docs/language.md lists them all
and a test asserts that every code here is documented and exercised by a bad-input test."""

from __future__ import annotations

CODES: dict[str, str] = {
    # syntax and files
    "E001": "syntax error: unexpected token or character",
    "E002": "unexpected end of file",
    "E003": "file cannot be read or is not UTF-8 text",
    "E004": "input is not a regular file (a directory, FIFO or device)",
    "E005": "file larger than the source size limit (16 MiB)",
    "E006": "input is not a task file (its name does not end in .sk)",
    # modules
    "E101": "module or file named by `use` not found",
    "E102": "a world, goal, randomize or learn block in an imported module",
    "E103": "`use` names a path that is not allowed (absolute, NUL byte, not .sk, too long)",
    "E104": "`use` leads outside the module folders (task folder, search path, stdlib)",
    "E105": "`use` path runs into a symlink loop",
    # names
    "E201": "duplicate declaration",
    "E202": "unknown type",
    "E203": "unknown predicate",
    "E204": "unknown object",
    "E205": "unknown skill",
    "E206": "unknown skill parameter",
    "E207": "unknown variable in a pre- or postcondition (not a parameter of the skill)",
    "E208": "cyclic type inheritance",
    "E209": "reserved name",
    "E210": "a comparison (`==`, `!=`) in a postcondition",
    "E211": "a comparison whose value is known before planning",
    # types and arity
    "E301": "argument type is not a subtype of the declared type",
    "E302": "wrong number of arguments",
    "E303": "unknown property for the object's type",
    "E304": "property value does not match the property's kind",
    "E305": "unknown property kind",
    "E306": "bad vector size",
    "E310": "property value outside the bounds its type declares (e.g. `radius: length > 0`)",
    "E311": "bad property bounds: on a kind that is not a quantity, two of one side, or empty",
    "E312": "unknown plug-in name: no installed tool or robot model of that name",
    # units
    "E401": "unknown unit",
    "E402": "unit has the wrong dimension",
    "E403": "a value with a dimension was given without a unit where one is required",
    "E404": "number out of range (not a finite double)",
    # parameters, ranges and priors
    "E501": "range low bound is not below its high bound",
    "E502": "default value outside the parameter's range",
    "E503": "prior outside the parameter's range or with a non-positive spread",
    "E504": "choice value not among the declared choices",
    "E505": "learnable parameter without a range",
    "E506": "integer parameter with a non-integer value",
    "E507": "bad or missing value for a parameter",
    # world, goal, randomisation
    "E601": "no goal declared in the task",
    "E602": "a start configuration is not a joint configuration",
    "E603": "bad randomisation target",
    "E604": "bad distribution or clip",
    "E605": "duplicate randomisation of the same target",
    "E606": "no world block in the task",
    "E610": "a randomisation can draw values outside the property's bounds",
    "E611": "`relative_to` references form a cycle",
    "E612": "an object is placed relative to an object without a position",
    "E613": "start configurations with different numbers of joint values",
    # learning
    "E701": "unknown reward term",
    "E702": "unknown or bad reward term argument",
    "E703": "unknown optimiser",
    "E704": "unknown or bad optimiser option",
    "E705": "unknown or bad learn setting",
    "E706": "fixed or freed parameter conflicts with its declaration",
    "E707": "objective without reward terms",
    "E720": "unknown quantity in a `require` line (only `success` can be required)",
    "E721": "required rate outside (0, 100] % or (0, 1], or written with a unit",
    "E722": "a quantity required twice",
    "E723": "a requirement compared with an operator other than `>=`",
    # planning
    "E801": "goal predicate unreachable: no skill adds it and the world facts do not hold it",
    "E802": "goal unsolvable: the planner proved no plan exists from the world facts",
    "E803": "planner failed or timed out",
    # warnings
    "W101": "skill declared in the task but never planned or used",
    "W102": "object declared but never used",
    "W103": "skill has no registered implementation: the tree can be exported but not executed",
    "W104": "learn setting or objective with no effect",
    "W105": "the time limit cut the search after a plan was found (the plan may vary)",
}
