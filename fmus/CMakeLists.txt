# One build for everything C. The machine's numbers come from scenarios/machine.toml through a
# generated header, so editing that file rebuilds what depends on it.
cmake_minimum_required(VERSION 3.18)
project(excavator_fmus LANGUAGES C)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
    set(CMAKE_BUILD_TYPE Release)
endif()
add_compile_options(-Wall -Wextra -Werror -pedantic)
set(CMAKE_C_VISIBILITY_PRESET hidden)

find_package(Python3 3.11 REQUIRED COMPONENTS Interpreter)

set(MACHINE_FILE ${CMAKE_CURRENT_SOURCE_DIR}/../scenarios/machine.toml CACHE FILEPATH "machine parameter file")
set(GENERATED_DIR ${CMAKE_BINARY_DIR}/generated)
add_custom_command(
    OUTPUT ${GENERATED_DIR}/machine_defaults.h
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/common/gen_machine.py
            ${MACHINE_FILE} ${GENERATED_DIR}/machine_defaults.h
    DEPENDS ${MACHINE_FILE} ${CMAKE_CURRENT_SOURCE_DIR}/common/gen_machine.py
    COMMENT "Generating machine_defaults.h from ${MACHINE_FILE}")
add_custom_target(machine_defaults DEPENDS ${GENERATED_DIR}/machine_defaults.h)

# Kinematic maps: a static library for the FMUs, a shared one for cosim.kinematics (ctypes).
set(KINEMATICS_SOURCES common/kinematics.c)
add_library(kinematics_static STATIC ${KINEMATICS_SOURCES})
add_library(excavator_kinematics SHARED ${KINEMATICS_SOURCES})
foreach(target kinematics_static excavator_kinematics)
    add_dependencies(${target} machine_defaults)
    target_include_directories(${target} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/common ${GENERATED_DIR})
    target_link_libraries(${target} PRIVATE m)
endforeach()
set_target_properties(kinematics_static PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_compile_definitions(excavator_kinematics PRIVATE EXC_KINEMATICS_SHARED)
set_target_properties(excavator_kinematics PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)


# Each physical model builds in its own folder (after the framework above, whose functions it uses).
foreach(model mechanics hydraulics)
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${model}/CMakeLists.txt)
        add_subdirectory(${model})
    endif()
endforeach()
