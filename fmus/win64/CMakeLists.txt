# The FMUs' binaries/win64 DLLs and the test host, cross-built with mingw-w64
# (../cmake/mingw-w64-x86_64.cmake). Configured and built by the main build (fmus/CMakeLists.txt)
# as an ExternalProject, from the list it writes of each FMU's sources and include directories:
# the sources and flags are those of the linux64 binaries.
cmake_minimum_required(VERSION 3.18)
project(excavator_fmus_win64 LANGUAGES C)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
add_compile_options(-Wall -Wextra -Werror -pedantic)
# C99's printf family (%zu) instead of msvcrt's, linked in statically: no other DLL needed
add_compile_definitions(__USE_MINGW_ANSI_STDIO=1)
set(CMAKE_C_VISIBILITY_PRESET hidden)

# win64_fmu(<NAME> [FMI3] SOURCES <.c files> INCLUDES <directories>): binaries/win64/<NAME>.dll in
# dll/, or with FMI3 the FMI 3.0 variant's binaries/x86_64-windows/<NAME>.dll in dll_fmi3/ (its
# fmi2* stay inside: FMI2_Export empty, as in the linux build). Only fmi2* (fmi3*) are exported
# (FMI2_Export / FMI3_Export are dllexport); libgcc linked in, so that the DLL needs nothing beyond
# KERNEL32 and msvcrt; stripped.
function(win64_fmu name)
    cmake_parse_arguments(FMU "FMI3" "" "SOURCES;INCLUDES" ${ARGN})
    set(target ${name})
    set(directory dll)
    if(FMU_FMI3)
        set(target ${name}_fmi3)
        set(directory dll_fmi3)
    endif()
    add_library(${target} SHARED ${FMU_SOURCES})
    target_include_directories(${target} PRIVATE ${FMU_INCLUDES})
    if(FMU_FMI3)
        target_compile_definitions(${target} PRIVATE "FMI2_Export=")
    endif()
    target_link_options(${target} PRIVATE -static-libgcc -Wl,--no-undefined -s)
    set_target_properties(${target} PROPERTIES PREFIX "" OUTPUT_NAME ${name}
                                               RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/${directory}
                                               ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib_${directory})
endfunction()
include(${FMU_LIST})

add_executable(fmu_sequence_host ${TEST_HOST})
target_include_directories(fmu_sequence_host PRIVATE ${FMI2_HEADERS} ${FMI3_HEADERS})
target_link_options(fmu_sequence_host PRIVATE -static-libgcc)
set_target_properties(fmu_sequence_host PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
