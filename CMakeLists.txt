# The compiled control tick etsc_gym._native (docs/native.md): a small C++ core next to
# pinocchio, built against the libraries of the pin, cmeel-eigen, cmeel-urdfdom-headers,
# proxsuite and mujoco wheels of the build environment (pinned exactly in pyproject.toml).
cmake_minimum_required(VERSION 3.18)
project(etsc_gym_native LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
# No -march: the wheels are built for the baseline x86-64 ABI, and code touching pinocchio's
# Eigen types must agree with their alignment (a -march=x86-64-v3 build crashed).

find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)

# Where the wheels put their files, asked from the build environment's package metadata (not
# from importing pinocchio: cmeel's .pth of an environment where pin is already installed can
# put that environment's pinocchio first on the path of pip's isolated build, whose own
# cmeel-eigen and proxsuite headers are then not beside it).
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import importlib.metadata as md, nanobind; print(nanobind.cmake_dir()); print(md.distribution('pin').locate_file('cmeel.prefix')); print(md.distribution('mujoco').locate_file('mujoco'))"
  OUTPUT_VARIABLE _wheel_dirs
  RESULT_VARIABLE _wheel_rc
  OUTPUT_STRIP_TRAILING_WHITESPACE)
if(NOT _wheel_rc EQUAL 0)
  message(FATAL_ERROR "etsc_gym._native: the build environment needs nanobind, pin and mujoco "
                      "(see build-system.requires in pyproject.toml)")
endif()
string(REPLACE "\n" ";" _wheel_dirs "${_wheel_dirs}")
list(GET _wheel_dirs 0 NANOBIND_CMAKE_DIR)
list(GET _wheel_dirs 1 CMEEL_PREFIX)
list(GET _wheel_dirs 2 MUJOCO_DIR)
message(STATUS "etsc_gym._native: cmeel prefix ${CMEEL_PREFIX}, mujoco ${MUJOCO_DIR}")

foreach(_hdr pinocchio/config.hpp eigen3/Eigen/Core urdfdom_headers/urdf_model/model.h
             proxsuite/proxqp/dense/dense.hpp)
  if(NOT EXISTS "${CMEEL_PREFIX}/include/${_hdr}")
    message(FATAL_ERROR "etsc_gym._native: ${CMEEL_PREFIX}/include/${_hdr} is missing: install "
                        "pin, cmeel-eigen, cmeel-urdfdom-headers and proxsuite (build-system.requires)")
  endif()
endforeach()
file(GLOB MUJOCO_LIBRARY "${MUJOCO_DIR}/libmujoco.so*")
if(NOT MUJOCO_LIBRARY)
  message(FATAL_ERROR "etsc_gym._native: no libmujoco.so* in ${MUJOCO_DIR}")
endif()
list(GET MUJOCO_LIBRARY 0 MUJOCO_LIBRARY)

list(APPEND CMAKE_PREFIX_PATH "${NANOBIND_CMAKE_DIR}")
find_package(nanobind CONFIG REQUIRED)

nanobind_add_module(
  _native NOMINSIZE
  src/native/model.cpp
  src/native/model_text.cpp
  src/native/state.cpp
  src/native/extended.cpp
  src/native/qp.cpp
  src/native/tick.cpp
  src/native/sim.cpp
  src/native/bindings.cpp
  src/native/sim_bindings.cpp
  src/native/runner.cpp
  src/native/step_summary.cpp
  src/native/runner_bindings.cpp
  src/native/batch.cpp
  src/native/batch_bindings.cpp)

# pinocchio's CMake config from the wheel does not configure (it asks for a urdfdom_headers
# config the wheels do not ship): its include directories, definitions and libraries by hand.
# boost_serialization (from the pin wheel's cmeel prefix) reads a described robot's Model from
# the text archive the Python side writes (src/native/model_text.cpp, docs/native.md).
target_include_directories(
  _native SYSTEM PRIVATE "${CMEEL_PREFIX}/include" "${CMEEL_PREFIX}/include/eigen3"
                         "${CMEEL_PREFIX}/include/urdfdom_headers" "${MUJOCO_DIR}/include")
target_compile_definitions(
  _native
  PRIVATE PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION
          BOOST_MPL_LIMIT_LIST_SIZE=30
          BOOST_MPL_LIMIT_VECTOR_SIZE=30
          BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS
          BOOST_FUSION_INVOKE_MAX_ARITY=12
          PINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION=3
          PINOCCHIO_URDFDOM_HEADERS_MINOR_VERSION=0
          PINOCCHIO_URDFDOM_HEADERS_PATCH_VERSION=0)
target_link_libraries(
  _native PRIVATE "${CMEEL_PREFIX}/lib/libpinocchio_default.so"
                  "${CMEEL_PREFIX}/lib/libpinocchio_parsers.so"
                  "${CMEEL_PREFIX}/lib/libboost_serialization.so" "${MUJOCO_LIBRARY}")

# At run time the module finds the wheels' libraries next to it in site-packages:
# <site-packages>/etsc_gym/_native*.so -> <site-packages>/cmeel.prefix/lib, <site-packages>/mujoco.
set_target_properties(
  _native PROPERTIES INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib;$ORIGIN/../mujoco"
                     BUILD_WITH_INSTALL_RPATH OFF)

install(TARGETS _native LIBRARY DESTINATION etsc_gym)
# The data directories ship inside the package (etsc_gym/model/paths.py finds them).
install(DIRECTORY assets/ DESTINATION etsc_gym/assets FILES_MATCHING PATTERN "*.xml" PATTERN "*.json")
install(DIRECTORY envs/ DESTINATION etsc_gym/env_specs FILES_MATCHING PATTERN "*.json")
