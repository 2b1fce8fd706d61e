find_package(GTest REQUIRED)
include(GoogleTest)

# One executable per header area; each file is listed here by its owner.
set(RPDHMM_CPP_TESTS
  test_api_contracts
  test_banded
  test_delta
  test_frames
  test_fuzz
  test_generator
  test_hmm
)
foreach(name IN LISTS RPDHMM_CPP_TESTS)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE rpdhmm::rpdhmm GTest::gtest GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endforeach()

# The contract and fuzz tests drive the CHOLMOD generator too when it is built.
if(TARGET rpdhmm_cholmod)
  foreach(name test_api_contracts test_fuzz)
    target_link_libraries(${name} PRIVATE rpdhmm::cholmod)
    target_compile_definitions(${name} PRIVATE RPDHMM_TEST_CHOLMOD=1)
  endforeach()
endif()

if(TARGET rpdhmm_cholmod AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/test_cholmod.cpp)
  add_executable(test_cholmod test_cholmod.cpp)
  target_link_libraries(test_cholmod PRIVATE rpdhmm::cholmod GTest::gtest GTest::gtest_main)
  gtest_discover_tests(test_cholmod DISCOVERY_TIMEOUT 60)
endif()

# The installed package works for an outside project: install this build into
# a fresh prefix, then configure, build and run tests/packaging against it.
# Not in a sanitizer build: the consumer is built without the sanitizers and
# cannot link the instrumented static library (scripts/sanitize.sh).
if(RPDHMM_SANITIZE)
  return()
endif()
add_test(NAME packaging.find_package_consumer
  COMMAND ${CMAKE_COMMAND}
    -DRPDHMM_BUILD_DIR=${PROJECT_BINARY_DIR}
    -DCONSUMER_SOURCE_DIR=${PROJECT_SOURCE_DIR}/tests/packaging
    -DEXAMPLE_SOURCE_DIR=${PROJECT_SOURCE_DIR}/examples/cpp
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/packaging
    -DCMAKE_GENERATOR=${CMAKE_GENERATOR}
    -DCONFIG=$<CONFIG>
    -P ${PROJECT_SOURCE_DIR}/tests/packaging/run_consumer.cmake)
set_tests_properties(packaging.find_package_consumer PROPERTIES TIMEOUT 300)
