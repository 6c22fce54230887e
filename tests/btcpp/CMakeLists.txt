# The BehaviorTree.CPP conformance harness (tests/test_btcpp.py; docs/planning.md).
#
# Either builds BehaviorTree.CPP from a source tree with it (-DSKILANG_BTCPP_SOURCE=DIR: the
# vendored release, static, without Groot/SQLite/examples/tests) or links an installed one
# found through CMAKE_PREFIX_PATH (find_package(behaviortree_cpp)).
cmake_minimum_required(VERSION 3.16)
project(skilang_btcpp_harness CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(SKILANG_BTCPP_SOURCE "" CACHE PATH "BehaviorTree.CPP source tree to build with the harness")

if(SKILANG_BTCPP_SOURCE)
    # The same options as shared/vendor/README.md's build line; FORCE so that BT.CPP's own
    # option() defaults (ON) do not win.
    set(BTCPP_SHARED_LIBS OFF CACHE BOOL "" FORCE)
    set(BTCPP_EXAMPLES OFF CACHE BOOL "" FORCE)
    set(BUILD_TESTING OFF CACHE BOOL "" FORCE)
    set(BTCPP_GROOT_INTERFACE OFF CACHE BOOL "" FORCE)
    set(BTCPP_SQLITE_LOGGING OFF CACHE BOOL "" FORCE)
    set(BTCPP_BUILD_TOOLS OFF CACHE BOOL "" FORCE)
    add_subdirectory(${SKILANG_BTCPP_SOURCE} behaviortree_cpp EXCLUDE_FROM_ALL)
else()
    # BT.CPP installs no version file; harness.cpp asserts version 4 when it is compiled.
    find_package(behaviortree_cpp REQUIRED)
endif()

add_executable(btcpp_harness harness.cpp)
target_link_libraries(btcpp_harness PRIVATE BT::behaviortree_cpp)
