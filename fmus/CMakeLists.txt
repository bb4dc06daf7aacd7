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

# The co-simulation master's step loop, for cosim.master (ctypes).
add_library(excavator_coupling SHARED common/coupling.c)
target_include_directories(excavator_coupling PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/common/fmi2)
set_target_properties(excavator_coupling PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

# FMI 3.0 Co-Simulation instances through the step loop's FMI 2.0 calls, for cosim.fmi3 (ctypes).
add_library(excavator_fmi3_adapter SHARED common/fmi3_adapter.c)
target_include_directories(excavator_fmi3_adapter PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/common/fmi2
                           ${CMAKE_CURRENT_SOURCE_DIR}/common/fmi3)
set_target_properties(excavator_fmi3_adapter PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

# The monolithic reference's right-hand side, for cosim.monolithic (ctypes).
add_library(excavator_monolithic SHARED common/monolithic.c)
target_include_directories(excavator_monolithic PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/common/fmi2)
target_link_libraries(excavator_monolithic PRIVATE m)
set_target_properties(excavator_monolithic PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

# FMUs. add_fmu(NAME <modelIdentifier> SOURCES <model .c files> [LIBRARIES <static libraries>]
#               [OUTPUT_DIRECTORY <dir, default build/fmus>])
# builds build/fmus/<NAME>.fmu from a model written against fmus/common/fmu_model.h:
#   <NAME>_describe  host program (model + fmu_describe.c) that writes modelDescription.xml, the
#                    GUID header and documentation/index.html from the model's variable table;
#   <NAME>           the binary (model + fmu_fmi2.c): depends on libc/libm only, exports only fmi2*;
#   <NAME>_fmu       the zip: modelDescription.xml, binaries/linux64/<NAME>.so, sources/ (everything
#                    needed to compile it elsewhere, listed in the XML's SourceFiles),
#                    documentation/index.html, and resources/ when the describe program wrote
#                    any (a model's default table, fmu_model.table_file).
#
# With the mingw-w64 cross compiler there (Debian's gcc-mingw-w64-x86-64; make installs it), every
# FMU also carries binaries/win64/<NAME>.dll, cross-built from the same sources by the project
# fmus/win64 (ExternalProject at the end of this file, toolchain cmake/mingw-w64-x86_64.cmake).
find_program(MINGW_C_COMPILER x86_64-w64-mingw32-gcc)
if(MINGW_C_COMPILER)
    set(FMU_WIN64 ON)
    set(WIN64_BINARY_DIR ${CMAKE_BINARY_DIR}/win64)
else()
    set(FMU_WIN64 OFF)
    message(WARNING "x86_64-w64-mingw32-gcc not found: the FMUs carry no binaries/win64 "
                    "(install gcc-mingw-w64-x86-64; make does)")
endif()
set(FMU_COMMON_DIR ${CMAKE_CURRENT_SOURCE_DIR}/common)
set(FMU_OUTPUT_DIR ${CMAKE_BINARY_DIR}/fmus)
set(FMU_FRAMEWORK_HEADERS
    ${FMU_COMMON_DIR}/fmu_model.h ${FMU_COMMON_DIR}/fmu_categories.h ${FMU_COMMON_DIR}/shared_ranges.h
    ${FMU_COMMON_DIR}/fmu_instance_info.h
    ${FMU_COMMON_DIR}/fmi2/fmi2Functions.h ${FMU_COMMON_DIR}/fmi2/fmi2FunctionTypes.h
    ${FMU_COMMON_DIR}/fmi2/fmi2TypesPlatform.h)

# package_fmu(FMU <.fmu> STAGE <dir> DESCRIPTION <modelDescription.xml> TARGET <binary target>
#             PLATFORM <folder> [WINDOWS_DLL <dll> WINDOWS_PLATFORM <folder>] [SOURCES <files>]
#             DOCUMENTATION <index.html> RESOURCES <describe's resources dir>)
# The command that stages an FMU's tree (its binaries under binaries/<platform>, sources/ when
# given) and zips it (fmu_package.cmake): add_fmu's for both FMI versions.
function(package_fmu)
    cmake_parse_arguments(P "" "FMU;STAGE;DESCRIPTION;TARGET;PLATFORM;WINDOWS_DLL;WINDOWS_PLATFORM;DOCUMENTATION;RESOURCES"
                          "SOURCES" ${ARGN})
    get_filename_component(directory ${P_FMU} DIRECTORY)
    get_target_property(name ${P_TARGET} OUTPUT_NAME)
    set(optional "")
    if(P_WINDOWS_DLL)
        list(APPEND optional COMMAND ${CMAKE_COMMAND} -E make_directory ${P_STAGE}/binaries/${P_WINDOWS_PLATFORM}
                             COMMAND ${CMAKE_COMMAND} -E copy ${P_WINDOWS_DLL}
                                     ${P_STAGE}/binaries/${P_WINDOWS_PLATFORM}/${name}.dll)
    endif()
    if(P_SOURCES)
        list(APPEND optional COMMAND ${CMAKE_COMMAND} -E make_directory ${P_STAGE}/sources
                             COMMAND ${CMAKE_COMMAND} -E copy ${P_SOURCES} ${P_STAGE}/sources/)
    endif()
    add_custom_command(
        OUTPUT ${P_FMU}
        COMMAND ${CMAKE_COMMAND} -E rm -rf ${P_STAGE}
        COMMAND ${CMAKE_COMMAND} -E make_directory ${P_STAGE}/binaries/${P_PLATFORM} ${P_STAGE}/documentation
                ${directory}
        COMMAND ${CMAKE_COMMAND} -E copy ${P_DESCRIPTION} ${P_STAGE}/modelDescription.xml
        COMMAND ${CMAKE_COMMAND} -E copy $<TARGET_FILE:${P_TARGET}> ${P_STAGE}/binaries/${P_PLATFORM}/${name}.so
        ${optional}
        COMMAND ${CMAKE_COMMAND} -E copy ${P_DOCUMENTATION} ${P_STAGE}/documentation/
        COMMAND ${CMAKE_COMMAND} -DSTAGE=${P_STAGE} -DRESOURCES=${P_RESOURCES} -DFMU=${P_FMU}
                -P ${FMU_COMMON_DIR}/fmu_package.cmake
        DEPENDS ${P_TARGET} ${P_DESCRIPTION} ${P_DOCUMENTATION} ${P_SOURCES} ${FMU_COMMON_DIR}/fmu_package.cmake
                ${P_WINDOWS_DLL}
        COMMENT "Packaging ${P_FMU}")
endfunction()

function(add_fmu)
    cmake_parse_arguments(FMU "" "NAME;OUTPUT_DIRECTORY" "SOURCES;LIBRARIES" ${ARGN})
    if(NOT FMU_OUTPUT_DIRECTORY)
        set(FMU_OUTPUT_DIRECTORY ${FMU_OUTPUT_DIR})
    endif()
    set(work ${CMAKE_BINARY_DIR}/fmu_work/${FMU_NAME})  # generated files
    set(stage ${work}/stage)                             # the FMU's tree, zipped
    list(TRANSFORM FMU_SOURCES PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/)

    # What sources/ ships: the framework, the model and its libraries' sources with the header beside
    # each .c, the framework's headers, the machine defaults and the generated GUID header.
    set(compiled ${FMU_COMMON_DIR}/fmu_fmi2.c ${FMU_SOURCES})
    foreach(library ${FMU_LIBRARIES})
        get_target_property(library_sources ${library} SOURCES)
        get_target_property(library_dir ${library} SOURCE_DIR)
        foreach(source ${library_sources})
            get_filename_component(source ${source} ABSOLUTE BASE_DIR ${library_dir})
            list(APPEND compiled ${source})
        endforeach()
    endforeach()
    list(REMOVE_DUPLICATES compiled)
    set(shipped ${FMU_FRAMEWORK_HEADERS} ${GENERATED_DIR}/machine_defaults.h ${work}/fmu_guid.h ${compiled})
    set(compiled_names "")
    foreach(source ${compiled})
        string(REGEX REPLACE "\\.c$" ".h" header ${source})
        if(EXISTS ${header})
            list(APPEND shipped ${header})
        endif()
        get_filename_component(name ${source} NAME)
        list(APPEND compiled_names ${name})
    endforeach()

    add_executable(${FMU_NAME}_describe ${FMU_COMMON_DIR}/fmu_describe.c ${FMU_SOURCES})
    add_dependencies(${FMU_NAME}_describe machine_defaults)
    target_include_directories(${FMU_NAME}_describe PRIVATE ${FMU_COMMON_DIR} ${GENERATED_DIR})
    target_link_libraries(${FMU_NAME}_describe PRIVATE ${FMU_LIBRARIES} m)
    add_custom_command(
        OUTPUT ${work}/modelDescription.xml ${work}/fmu_guid.h ${work}/index.html ${work}/fmi3/modelDescription.xml
        COMMAND ${CMAKE_COMMAND} -E make_directory ${work}/resources ${work}/fmi3
        COMMAND ${FMU_NAME}_describe ${work} ${compiled_names}
        DEPENDS ${FMU_NAME}_describe
        COMMENT "Describing ${FMU_NAME} (modelDescription.xml, GUID)")
    # one target owns the description, which the binaries (GUID header) and the zip need
    add_custom_target(${FMU_NAME}_description DEPENDS ${work}/modelDescription.xml ${work}/fmu_guid.h
                                                      ${work}/index.html ${work}/fmi3/modelDescription.xml)

    add_library(${FMU_NAME} SHARED ${compiled} ${work}/fmu_guid.h)
    add_dependencies(${FMU_NAME} machine_defaults ${FMU_NAME}_description)
    target_include_directories(${FMU_NAME} PRIVATE ${FMU_COMMON_DIR} ${FMU_COMMON_DIR}/fmi2 ${GENERATED_DIR} ${work})
    # Only fmi2* are exported (hidden visibility, FMI2_Export); libgcc linked in, so that the
    # binary needs nothing beyond libc and libm; no undefined symbol left for the loader to find.
    target_link_options(${FMU_NAME} PRIVATE -static-libgcc -Wl,--no-undefined -Wl,--exclude-libs,ALL)
    target_link_libraries(${FMU_NAME} PRIVATE ${FMU_LIBRARIES} m)
    set_target_properties(${FMU_NAME} PROPERTIES PREFIX "" OUTPUT_NAME ${FMU_NAME}
                                                 LIBRARY_OUTPUT_DIRECTORY ${work}/lib)

    # the win64 DLLs (both FMI versions): the same compiled sources, with the same include
    # directories (those of the framework, of the generated headers and of each source)
    set(win64_dll "")
    set(win64_dll3 "")
    if(FMU_WIN64)
        set(includes ${FMU_COMMON_DIR} ${FMU_COMMON_DIR}/fmi2 ${GENERATED_DIR} ${work})
        foreach(source ${compiled})
            get_filename_component(directory ${source} DIRECTORY)
            list(APPEND includes ${directory})
        endforeach()
        list(REMOVE_DUPLICATES includes)
        set_property(GLOBAL APPEND PROPERTY WIN64_FMU_LIST
                     "win64_fmu(${FMU_NAME} SOURCES ${compiled} INCLUDES ${includes})"
                     "win64_fmu(${FMU_NAME} FMI3 SOURCES ${compiled} ${FMU_COMMON_DIR}/fmu_fmi3.c INCLUDES ${includes} ${FMU_COMMON_DIR}/fmi3)")
        set_property(GLOBAL APPEND PROPERTY WIN64_FMU_NAMES ${FMU_NAME})
        set(win64_dll WINDOWS_DLL ${WIN64_BINARY_DIR}/dll/${FMU_NAME}.dll WINDOWS_PLATFORM win64)
        set(win64_dll3 WINDOWS_DLL ${WIN64_BINARY_DIR}/dll_fmi3/${FMU_NAME}.dll WINDOWS_PLATFORM x86_64-windows)
    endif()

    set(fmu ${FMU_OUTPUT_DIRECTORY}/${FMU_NAME}.fmu)
    package_fmu(FMU ${fmu} STAGE ${stage} DESCRIPTION ${work}/modelDescription.xml TARGET ${FMU_NAME}
                PLATFORM linux64 ${win64_dll} SOURCES ${shipped} DOCUMENTATION ${work}/index.html
                RESOURCES ${work}/resources)
    add_custom_target(${FMU_NAME}_fmu ALL DEPENDS ${fmu})
    if(FMU_WIN64)
        add_dependencies(${FMU_NAME}_fmu win64_binaries)
    endif()

    # The FMI 3.0 variant, <output>/fmi3/<NAME>.fmu: the same sources with the FMI 3.0 layer
    # (fmu_fmi3.c) over the framework, whose fmi2* stay inside (FMI2_Export empty); its description
    # fmi3/modelDescription.xml from the same table; binaries/x86_64-linux (FMI 3.0's platform name).
    add_library(${FMU_NAME}_fmi3 SHARED ${compiled} ${FMU_COMMON_DIR}/fmu_fmi3.c ${work}/fmu_guid.h)
    add_dependencies(${FMU_NAME}_fmi3 machine_defaults ${FMU_NAME}_description)
    target_include_directories(${FMU_NAME}_fmi3 PRIVATE ${FMU_COMMON_DIR} ${FMU_COMMON_DIR}/fmi2
                               ${FMU_COMMON_DIR}/fmi3 ${GENERATED_DIR} ${work})
    target_compile_definitions(${FMU_NAME}_fmi3 PRIVATE "FMI2_Export=")
    target_link_options(${FMU_NAME}_fmi3 PRIVATE -static-libgcc -Wl,--no-undefined -Wl,--exclude-libs,ALL)
    target_link_libraries(${FMU_NAME}_fmi3 PRIVATE ${FMU_LIBRARIES} m)
    set_target_properties(${FMU_NAME}_fmi3 PROPERTIES PREFIX "" OUTPUT_NAME ${FMU_NAME}
                                                      LIBRARY_OUTPUT_DIRECTORY ${work}/lib_fmi3)
    set(fmu3 ${FMU_OUTPUT_DIRECTORY}/fmi3/${FMU_NAME}.fmu)
    package_fmu(FMU ${fmu3} STAGE ${work}/stage_fmi3 DESCRIPTION ${work}/fmi3/modelDescription.xml
                TARGET ${FMU_NAME}_fmi3 PLATFORM x86_64-linux ${win64_dll3} DOCUMENTATION ${work}/index.html
                RESOURCES ${work}/resources)
    add_custom_target(${FMU_NAME}_fmu3 ALL DEPENDS ${fmu3})
    if(FMU_WIN64)
        add_dependencies(${FMU_NAME}_fmu3 win64_binaries)
    endif()
endfunction()

# A test model of the framework itself (tests/test_fmu_framework.py), kept apart from the machine's FMUs.
add_fmu(NAME FmuFrameworkTest SOURCES common/fmu_framework_test.c OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/test_fmus)
add_subdirectory(controller)
add_subdirectory(trajectory)
add_subdirectory(driver)


# Each physical model builds in its own folder (after the framework above, whose functions it uses).
foreach(model mechanics hydraulics)
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${model}/CMakeLists.txt)
        add_subdirectory(${model})
    endif()
endforeach()

# The win64 DLLs of every FMU above and the test host tests/fmu_sequence_host.c, cross-built in
# build/win64 from the list of each FMU's sources and include directories written here.
if(FMU_WIN64)
    include(ExternalProject)
    get_property(win64_list GLOBAL PROPERTY WIN64_FMU_LIST)
    get_property(win64_names GLOBAL PROPERTY WIN64_FMU_NAMES)
    list(JOIN win64_list "\n" win64_lines)
    file(CONFIGURE OUTPUT ${CMAKE_BINARY_DIR}/win64_fmus.cmake CONTENT "${win64_lines}\n" @ONLY)
    set(win64_outputs ${WIN64_BINARY_DIR}/bin/fmu_sequence_host.exe)
    set(win64_describe "")
    foreach(name ${win64_names})
        list(APPEND win64_outputs ${WIN64_BINARY_DIR}/dll/${name}.dll ${WIN64_BINARY_DIR}/dll_fmi3/${name}.dll)
        list(APPEND win64_describe ${name}_description)
    endforeach()
    ExternalProject_Add(win64_binaries
        SOURCE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/win64
        BINARY_DIR ${WIN64_BINARY_DIR}
        CMAKE_ARGS -DCMAKE_TOOLCHAIN_FILE=${CMAKE_CURRENT_SOURCE_DIR}/cmake/mingw-w64-x86_64.cmake
                   -DCMAKE_BUILD_TYPE=${CMAKE_BUILD_TYPE} -DFMU_LIST=${CMAKE_BINARY_DIR}/win64_fmus.cmake
                   -DFMI2_HEADERS=${FMU_COMMON_DIR}/fmi2 -DFMI3_HEADERS=${FMU_COMMON_DIR}/fmi3
                   -DTEST_HOST=${CMAKE_CURRENT_SOURCE_DIR}/../tests/fmu_sequence_host.c
        BUILD_ALWAYS ON
        INSTALL_COMMAND ""
        BUILD_BYPRODUCTS ${win64_outputs}
        DEPENDS machine_defaults ${win64_describe})
endif()

# The same test host for linux64, beside the win64 one (tests/test_win64.py).
add_executable(fmu_sequence_host ${CMAKE_CURRENT_SOURCE_DIR}/../tests/fmu_sequence_host.c)
target_include_directories(fmu_sequence_host PRIVATE ${FMU_COMMON_DIR}/fmi2 ${FMU_COMMON_DIR}/fmi3)
target_link_libraries(fmu_sequence_host PRIVATE ${CMAKE_DL_LIBS})
set_target_properties(fmu_sequence_host PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
