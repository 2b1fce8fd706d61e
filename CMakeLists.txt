cmake_minimum_required(VERSION 3.18...4.5)

# One version for the wheel and the C++ package: scikit-build-core passes the
# one from pyproject.toml; a plain CMake build reads the same file.
if(DEFINED SKBUILD_PROJECT_VERSION)
  set(_rpdhmm_version "${SKBUILD_PROJECT_VERSION}")
else()
  file(READ "${CMAKE_CURRENT_SOURCE_DIR}/pyproject.toml" _pyproject)
  string(REGEX MATCH "\nversion = \"([0-9]+\\.[0-9]+\\.[0-9]+)\"" _ "${_pyproject}")
  set(_rpdhmm_version "${CMAKE_MATCH_1}")
endif()

project(rpdhmm VERSION ${_rpdhmm_version} LANGUAGES CXX
        DESCRIPTION "Reference-point-dependent trajectory HMMs")

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")

if(DEFINED SKBUILD)
  set(_rpdhmm_default_tests OFF)
  set(_rpdhmm_default_python ON)
else()
  set(_rpdhmm_default_tests OFF)
  set(_rpdhmm_default_python OFF)
endif()

option(RPDHMM_WITH_CHOLMOD "Build the CHOLMOD (SuiteSparse) sparse generator" ON)
option(RPDHMM_BUILD_PYTHON "Build the pybind11 extension rpdhmm._core" ${_rpdhmm_default_python})
option(RPDHMM_BUILD_TESTS "Build the C++ tests (ctest; needs GoogleTest, and KDL for the cross-check)" ${_rpdhmm_default_tests})
option(RPDHMM_BUILD_KDL_TEST "Build the Orocos KDL kinematics cross-check (needs KDL)" ON)
option(RPDHMM_NATIVE "Compile for this machine's CPU (-march=native)" OFF)
set(RPDHMM_SANITIZE "" CACHE STRING "Sanitizers for the C++ build, e.g. address,undefined")

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)

if(RPDHMM_WITH_CHOLMOD)
  find_package(CHOLMOD)
  if(NOT CHOLMOD_FOUND)
    message(STATUS "rpdhmm: CHOLMOD not found; the sparse generator is not built")
  endif()
endif()

set(_rpdhmm_warnings -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor)
if(RPDHMM_NATIVE AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND
   CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  # GCC 12's AVX-512 intrinsics pass placeholder operands (_mm512_undefined_pd)
  # that its uninitialised-value warnings then report, hundreds of times, in
  # every caller (GCC bug 105593, fixed in GCC 13). The portable and sanitizer
  # builds keep the warnings.
  list(APPEND _rpdhmm_warnings -Wno-maybe-uninitialized -Wno-uninitialized)
endif()
if(RPDHMM_SANITIZE)
  add_compile_options(-fsanitize=${RPDHMM_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${RPDHMM_SANITIZE})
endif()

# --- the core library --------------------------------------------------------
add_library(rpdhmm
  cpp/src/check.cpp
  cpp/src/delta.cpp
  cpp/src/banded.cpp
  cpp/src/generator.cpp
  cpp/src/clearance.cpp
  cpp/src/hmm.cpp
  cpp/src/hmm_em.cpp
  cpp/src/hmm_kernels.cpp
  cpp/src/frames.cpp
)
add_library(rpdhmm::rpdhmm ALIAS rpdhmm)
target_include_directories(rpdhmm PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/cpp/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(rpdhmm PUBLIC Eigen3::Eigen)
target_compile_features(rpdhmm PUBLIC cxx_std_17)
target_compile_options(rpdhmm PRIVATE ${_rpdhmm_warnings})
target_compile_definitions(rpdhmm PRIVATE RPDHMM_VERSION_STRING="${PROJECT_VERSION}")
if(RPDHMM_NATIVE)
  # PUBLIC: every translation unit that sees Eigen types of this library must
  # agree on the vector width (Eigen's alignment), so users compile with it too.
  target_compile_options(rpdhmm PUBLIC -march=native)
endif()
set_target_properties(rpdhmm PROPERTIES EXPORT_NAME rpdhmm VERSION ${PROJECT_VERSION})
find_package(Threads REQUIRED)
target_link_libraries(rpdhmm PUBLIC Threads::Threads)

set(_rpdhmm_targets rpdhmm)
if(CHOLMOD_FOUND)
  add_library(rpdhmm_cholmod cpp/src/cholmod_generator.cpp)
  add_library(rpdhmm::cholmod ALIAS rpdhmm_cholmod)
  target_link_libraries(rpdhmm_cholmod PUBLIC rpdhmm CHOLMOD::CHOLMOD)
  target_compile_options(rpdhmm_cholmod PRIVATE ${_rpdhmm_warnings})
  set_target_properties(rpdhmm_cholmod PROPERTIES EXPORT_NAME cholmod)
  list(APPEND _rpdhmm_targets rpdhmm_cholmod)
endif()

# --- the Python extension ----------------------------------------------------
if(RPDHMM_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  if(NOT DEFINED SKBUILD)
    execute_process(COMMAND "${Python_EXECUTABLE}" -m pybind11 --cmakedir
                    OUTPUT_VARIABLE pybind11_DIR OUTPUT_STRIP_TRAILING_WHITESPACE)
  endif()
  find_package(pybind11 CONFIG REQUIRED)
  python_add_library(_core MODULE WITH_SOABI
    python/src/module.cpp
    python/src/bind_delta.cpp
    python/src/bind_generator.cpp
    python/src/bind_hmm.cpp
    python/src/bind_frames.cpp
  )
  target_link_libraries(_core PRIVATE pybind11::headers rpdhmm)
  target_compile_definitions(_core PRIVATE RPDHMM_VERSION_STRING="${PROJECT_VERSION}")
  if(CHOLMOD_FOUND)
    target_link_libraries(_core PRIVATE rpdhmm_cholmod)
    target_compile_definitions(_core PRIVATE RPDHMM_HAS_CHOLMOD=1)
  endif()
  if(RPDHMM_NATIVE)
    target_compile_definitions(_core PRIVATE RPDHMM_NATIVE_BUILD=1)
  endif()
  install(TARGETS _core LIBRARY DESTINATION rpdhmm COMPONENT python)
endif()

# --- install and export the C++ package ----------------------------------------
install(TARGETS ${_rpdhmm_targets} EXPORT rpdhmmTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT devel
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT devel
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY cpp/include/rpdhmm DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT devel)
set(_rpdhmm_cmakedir ${CMAKE_INSTALL_LIBDIR}/cmake/rpdhmm)
install(EXPORT rpdhmmTargets NAMESPACE rpdhmm:: DESTINATION ${_rpdhmm_cmakedir} COMPONENT devel)
set(RPDHMM_HAS_CHOLMOD ${CHOLMOD_FOUND})
configure_package_config_file(cmake/rpdhmmConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/rpdhmmConfig.cmake INSTALL_DESTINATION ${_rpdhmm_cmakedir})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/rpdhmmConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/rpdhmmConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/rpdhmmConfigVersion.cmake
              cmake/FindCHOLMOD.cmake
        DESTINATION ${_rpdhmm_cmakedir} COMPONENT devel)

# --- tests ---------------------------------------------------------------------
if(RPDHMM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
  if(RPDHMM_BUILD_KDL_TEST AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/tests/kdl/CMakeLists.txt)
    add_subdirectory(tests/kdl)
  endif()
endif()
