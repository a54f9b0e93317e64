cmake_minimum_required(VERSION 3.18...3.31)
project(mivs LANGUAGES CXX)

# On by default: pip builds from source on the machine that runs the kernel. Turn it
# off (-DMIVS_NATIVE=OFF, or CMAKE_ARGS) to build a wheel for other machines.
option(MIVS_NATIVE "Compile for the build machine's instruction set (-march=native)" ON)
option(MIVS_WERROR "Treat warnings as errors" OFF)
option(MIVS_PYTHON "Build the Python extension _core" ON)
option(MIVS_BUILD_TESTS "Build the C++ unit tests (GoogleTest)" OFF)
option(MIVS_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

if(MIVS_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

if(MIVS_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
endif()
# Eigen: a system copy when there is one, else the cmeel-eigen wheel (a build requirement).
find_package(Eigen3 3.4 QUIET NO_MODULE)
if(NOT Eigen3_FOUND AND MIVS_PYTHON)
  execute_process(COMMAND ${Python_EXECUTABLE} -m cmeel cmake
                  OUTPUT_VARIABLE _cmeel_prefix OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  list(APPEND CMAKE_PREFIX_PATH ${_cmeel_prefix})
  find_package(Eigen3 3.4 REQUIRED NO_MODULE)
endif()
if(NOT Eigen3_FOUND)
  find_package(Eigen3 3.4 REQUIRED NO_MODULE)
endif()

add_library(mivs_core STATIC
  cpp/src/histogram.cpp
  cpp/src/mutual_information.cpp
  cpp/src/photometric.cpp
  cpp/src/pixel_set.cpp
  cpp/src/validate.cpp)
target_include_directories(mivs_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
target_link_libraries(mivs_core PUBLIC Eigen3::Eigen)
target_compile_options(mivs_core PRIVATE -Wall -Wextra -Wpedantic $<$<BOOL:${MIVS_WERROR}>:-Werror>)

if(MIVS_PYTHON)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core MODULE
    cpp/bindings/module.cpp
    cpp/bindings/bind_bspline.cpp
    cpp/bindings/bind_mi.cpp
    cpp/bindings/bind_photometric.cpp
    cpp/bindings/bind_interaction.cpp)
  target_link_libraries(_core PRIVATE mivs_core)
  target_compile_options(_core PRIVATE -Wall -Wextra $<$<BOOL:${MIVS_WERROR}>:-Werror>)
  install(TARGETS _core DESTINATION mivs)
endif()

if(MIVS_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_executable(mivs_tests tests/cpp/test_bspline.cpp tests/cpp/test_mutual_information.cpp)
  target_link_libraries(mivs_tests PRIVATE mivs_core GTest::gtest_main)
  target_compile_options(mivs_tests PRIVATE -Wall -Wextra)
  include(GoogleTest)
  gtest_discover_tests(mivs_tests)
endif()

if(MIVS_NATIVE)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=native MIVS_HAS_MARCH_NATIVE)
  if(MIVS_HAS_MARCH_NATIVE)
    target_compile_options(mivs_core PUBLIC -march=native)
  endif()
  # the kernels' SIMD loops run ~10 % faster in 512-bit vectors where the CPU has them
  check_cxx_compiler_flag(-mprefer-vector-width=512 MIVS_HAS_VECTOR_WIDTH)
  if(MIVS_HAS_MARCH_NATIVE AND MIVS_HAS_VECTOR_WIDTH)
    target_compile_options(mivs_core PUBLIC -mprefer-vector-width=512)
  endif()
endif()

