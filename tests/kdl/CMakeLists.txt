# Orocos KDL cross-check of the PA-10 URDF (SPEC §8).
#
# A separate executable, never linked with Pinocchio (two urdfdom, Boost and
# tinyxml2 versions in one process interpose symbols): it parses
# python/rpdhmm/robots/pa10.urdf with kdl_parser and compares KDL's forward
# kinematics with the Pinocchio poses committed in pa10_fk_fixture.csv
# (written by make_fixture.py), then checks that KDL's own IK solver reaches
# those poses.
#
# Pulled in by the top level with add_subdirectory(tests/kdl) when
# RPDHMM_BUILD_KDL_TEST is ON, or configured on its own:
#   cmake -S tests/kdl -B build-kdl && cmake --build build-kdl && ctest --test-dir build-kdl
#
# Needs (Debian 12 / 13): liborocos-kdl-dev libkdl-parser-dev liburdfdom-dev
# libgtest-dev libeigen3-dev. find_package(kdl_parser) is broken on Debian
# (it wants ament and a Python module), so kdl_parser is found by hand.

cmake_minimum_required(VERSION 3.16)
if(CMAKE_CURRENT_SOURCE_DIR STREQUAL CMAKE_SOURCE_DIR)
  project(rpdhmm_kdl_crosscheck LANGUAGES CXX)
  enable_testing()
endif()

find_package(orocos_kdl QUIET)
find_package(Eigen3 3.3 QUIET NO_MODULE)
find_package(urdfdom QUIET)
find_package(GTest QUIET)
find_library(RPDHMM_KDL_PARSER_LIBRARY NAMES kdl_parser)
find_path(RPDHMM_KDL_PARSER_INCLUDE_DIR kdl_parser/kdl_parser.hpp)
find_library(RPDHMM_OROCOS_KDL_LIBRARY NAMES orocos-kdl orocos_kdl
             HINTS ${orocos_kdl_LIBRARY_DIRS})
find_path(RPDHMM_OROCOS_KDL_INCLUDE_DIR kdl/chain.hpp HINTS ${orocos_kdl_INCLUDE_DIRS})
# kdl_parser.hpp includes <urdf_model/model.h> and TinyXML headers
find_path(RPDHMM_URDF_MODEL_INCLUDE_DIR urdf_model/model.h HINTS ${urdfdom_INCLUDE_DIRS})

set(_missing "")
foreach(_v RPDHMM_KDL_PARSER_LIBRARY RPDHMM_KDL_PARSER_INCLUDE_DIR
           RPDHMM_OROCOS_KDL_LIBRARY RPDHMM_OROCOS_KDL_INCLUDE_DIR
           RPDHMM_URDF_MODEL_INCLUDE_DIR)
  if(NOT ${_v})
    list(APPEND _missing ${_v})
  endif()
endforeach()
if(NOT TARGET Eigen3::Eigen)
  list(APPEND _missing Eigen3)
endif()
if(NOT GTest_FOUND)
  list(APPEND _missing GTest)
endif()
if(_missing)
  message(WARNING "KDL cross-check not built, missing: ${_missing}. "
                  "On Debian: apt-get install liborocos-kdl-dev libkdl-parser-dev "
                  "liburdfdom-dev libgtest-dev libeigen3-dev")
  return()
endif()

set(RPDHMM_PA10_URDF "${CMAKE_CURRENT_SOURCE_DIR}/../../python/rpdhmm/robots/pa10.urdf"
    CACHE FILEPATH "PA-10 URDF checked by the KDL cross-check")
set(RPDHMM_PA10_FIXTURE "${CMAKE_CURRENT_SOURCE_DIR}/pa10_fk_fixture.csv"
    CACHE FILEPATH "Pinocchio poses the KDL cross-check compares against")

add_executable(rpdhmm_kdl_crosscheck kdl_crosscheck.cpp)
target_compile_features(rpdhmm_kdl_crosscheck PRIVATE cxx_std_17)
target_include_directories(rpdhmm_kdl_crosscheck PRIVATE
  ${RPDHMM_KDL_PARSER_INCLUDE_DIR} ${RPDHMM_OROCOS_KDL_INCLUDE_DIR}
  ${RPDHMM_URDF_MODEL_INCLUDE_DIR})
target_link_libraries(rpdhmm_kdl_crosscheck PRIVATE
  ${RPDHMM_KDL_PARSER_LIBRARY} ${RPDHMM_OROCOS_KDL_LIBRARY} Eigen3::Eigen GTest::gtest)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(rpdhmm_kdl_crosscheck PRIVATE -Wall -Wextra)
endif()

add_test(NAME kdl_crosscheck_pa10
         COMMAND rpdhmm_kdl_crosscheck "${RPDHMM_PA10_URDF}" "${RPDHMM_PA10_FIXTURE}")
