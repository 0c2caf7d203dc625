cmake_minimum_required(VERSION 3.25...4.5)
project(cdhssrl VERSION 0.1.0 LANGUAGES C CXX)

option(CDHSSRL_BUILD_TESTS "Build the GoogleTest units and register them with ctest" OFF)
option(CDHSSRL_BUILD_PYTHON "Build the pybind11 extension cdhssrl._core" ON)
option(CDHSSRL_WERROR "Treat compiler warnings as errors" OFF)
# Row capacities of the embedded OSQP workspaces of the native safety projection (one
# generated workspace per capacity; a projector with max_rows M uses the smallest >= M,
# padding the unused rows). 33 is SafetyParams' default max_rows.
set(CDHSSRL_OSQP_SHAPES "16;32;33;64" CACHE STRING "row capacities of the embedded projection QPs")

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Dependencies from Debian's packages (scripts/install_system_deps.sh installs them).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(PkgConfig REQUIRED)
pkg_check_modules(ODE REQUIRED IMPORTED_TARGET ode)   # ODE 0.16 ships no CMake config
find_package(ompl REQUIRED)                          # lower case: the Debian config is omplConfig.cmake
find_package(Threads REQUIRED)

# ---- Embedded OSQP (the native safety projection's solver).
# OSQP's embedded C sources and its code generator come from the installed osqp Python
# package (a build requirement, Apache-2.0); the workspaces for the projection's fixed
# shapes are generated into the build folder at configure time. Nothing of OSQP lives in
# the repository.
if(NOT CDHSSRL_PYTHON_FOR_CODEGEN)
  if(Python_EXECUTABLE)
    set(CDHSSRL_PYTHON_FOR_CODEGEN ${Python_EXECUTABLE})
  else()
    find_package(Python 3.10 REQUIRED COMPONENTS Interpreter)
    set(CDHSSRL_PYTHON_FOR_CODEGEN ${Python_EXECUTABLE})
  endif()
endif()
execute_process(
  COMMAND ${CDHSSRL_PYTHON_FOR_CODEGEN} -c "import osqp, os; print(os.path.dirname(osqp.__file__))"
  OUTPUT_VARIABLE CDHSSRL_OSQP_PKG OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _osqp_rc)
set(CDHSSRL_OSQP_SRC ${CDHSSRL_OSQP_PKG}/codegen/codegen_src)
if(NOT _osqp_rc EQUAL 0 OR NOT EXISTS ${CDHSSRL_OSQP_SRC}/src/osqp_api.c)
  message(FATAL_ERROR "osqp: the Python package osqp (>= 1.0, with osqp/codegen/codegen_src) is needed "
                      "to build the native safety projection; not found for ${CDHSSRL_PYTHON_FOR_CODEGEN}")
endif()
set(CDHSSRL_OSQP_GEN ${CMAKE_CURRENT_BINARY_DIR}/osqp_embedded)
set(_osqp_stamp "${CDHSSRL_OSQP_GEN}/.stamp_${CDHSSRL_OSQP_SHAPES}")
string(REPLACE ";" "_" _osqp_stamp "${_osqp_stamp}")
if(NOT EXISTS ${_osqp_stamp} OR ${CMAKE_CURRENT_SOURCE_DIR}/cmake/osqp_projection_codegen.py IS_NEWER_THAN ${_osqp_stamp})
  file(REMOVE_RECURSE ${CDHSSRL_OSQP_GEN})
  execute_process(
    COMMAND ${CDHSSRL_PYTHON_FOR_CODEGEN} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/osqp_projection_codegen.py
            ${CDHSSRL_OSQP_GEN} ${CDHSSRL_OSQP_SHAPES}
    RESULT_VARIABLE _gen_rc)
  if(NOT _gen_rc EQUAL 0)
    message(FATAL_ERROR "osqp: generating the embedded projection workspaces failed")
  endif()
  file(TOUCH ${_osqp_stamp})
endif()
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmake/osqp_projection_codegen.py)
file(GLOB CDHSSRL_OSQP_LIB_SOURCES ${CDHSSRL_OSQP_SRC}/src/*.c)
file(GLOB CDHSSRL_OSQP_WS_SOURCES ${CDHSSRL_OSQP_GEN}/*.c)
add_library(cdhssrl_osqp STATIC ${CDHSSRL_OSQP_LIB_SOURCES} ${CDHSSRL_OSQP_WS_SOURCES})
# Hidden symbols: the osqp Python extension exports the same (non-embedded) API names.
set_target_properties(cdhssrl_osqp PROPERTIES POSITION_INDEPENDENT_CODE ON C_VISIBILITY_PRESET hidden)
target_include_directories(cdhssrl_osqp SYSTEM PUBLIC ${CDHSSRL_OSQP_GEN} ${CDHSSRL_OSQP_SRC}/inc/public
                           ${CMAKE_CURRENT_SOURCE_DIR}/cpp/src/osqp_embed)
target_include_directories(cdhssrl_osqp SYSTEM PRIVATE ${CDHSSRL_OSQP_SRC}/inc/private)
target_link_libraries(cdhssrl_osqp PRIVATE m)

# The core library: everything the bindings and the C++ units share.
file(GLOB CDHSSRL_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/src/*.cpp)
add_library(cdhssrl_core STATIC ${CDHSSRL_CORE_SOURCES})
add_library(cdhssrl::core ALIAS cdhssrl_core)
set_target_properties(cdhssrl_core PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_include_directories(cdhssrl_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
target_include_directories(cdhssrl_core SYSTEM PUBLIC ${OMPL_INCLUDE_DIRS})
target_link_libraries(cdhssrl_core PUBLIC Eigen3::Eigen PkgConfig::ODE ${OMPL_LIBRARIES} Threads::Threads)
target_link_libraries(cdhssrl_core PRIVATE cdhssrl_osqp)
target_compile_options(cdhssrl_core PRIVATE -Wall -Wextra -Wpedantic $<$<BOOL:${CDHSSRL_WERROR}>:-Werror>)

if(CDHSSRL_BUILD_PYTHON)
  find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  file(GLOB CDHSSRL_BINDING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bindings/*.cpp)
  pybind11_add_module(_core MODULE ${CDHSSRL_BINDING_SOURCES})
  target_link_libraries(_core PRIVATE cdhssrl::core)
  target_include_directories(_core PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/bindings)
  target_compile_definitions(_core PRIVATE CDHSSRL_VERSION="${PROJECT_VERSION}")
  if(SKBUILD)
    install(TARGETS _core DESTINATION cdhssrl)
  endif()
endif()

if(CDHSSRL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()
