# The Hydraulics FMU: the circuit's equations (hydraulics.c), its own implicit integrator
# (trbdf2.c) and the FMU around them (hydraulics_fmu.c).
add_fmu(NAME Hydraulics SOURCES hydraulics_fmu.c hydraulics.c trbdf2.c)

# Benchmark host for bench/hydraulics.py (not shipped): the same equations with the FMU's
# integrator and with SUNDIALS CVODE linked statically, where Debian's libsundials-dev is there.
find_path(SUNDIALS_INCLUDE_DIR cvode/cvode.h)
find_library(SUNDIALS_CVODE_STATIC NAMES libsundials_cvode.a)
if(SUNDIALS_INCLUDE_DIR AND SUNDIALS_CVODE_STATIC)
    add_executable(hydraulics_step_bench step_bench.c hydraulics.c trbdf2.c)
    add_dependencies(hydraulics_step_bench machine_defaults)
    target_include_directories(hydraulics_step_bench PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${FMU_COMMON_DIR}
                               ${GENERATED_DIR})
    target_include_directories(hydraulics_step_bench SYSTEM PRIVATE ${SUNDIALS_INCLUDE_DIR})
    target_link_libraries(hydraulics_step_bench PRIVATE ${SUNDIALS_CVODE_STATIC} m)
    set_target_properties(hydraulics_step_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
endif()
