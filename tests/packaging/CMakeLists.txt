# An outside project that uses the installed rpdhmm C++ package.
cmake_minimum_required(VERSION 3.18...4.5)
project(rpdhmm_consumer LANGUAGES CXX)
find_package(rpdhmm 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE rpdhmm::rpdhmm)
# The README's C++ example, built against the installed package.
add_executable(generate ${CMAKE_CURRENT_LIST_DIR}/../../examples/cpp/generate.cpp)
target_link_libraries(generate PRIVATE rpdhmm::rpdhmm)
if(TARGET rpdhmm::cholmod)
  target_link_libraries(consumer PRIVATE rpdhmm::cholmod)
  target_compile_definitions(consumer PRIVATE CONSUMER_HAS_CHOLMOD=1)
endif()
