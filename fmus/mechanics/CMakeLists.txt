# Equations of motion of the attachment: a shared library for the Python side (cosim.dynamics).
add_library(excavator_mechanics SHARED attachment.c ${CMAKE_CURRENT_SOURCE_DIR}/../common/kinematics.c)
add_dependencies(excavator_mechanics machine_defaults)
target_include_directories(excavator_mechanics PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../common ${GENERATED_DIR})
target_compile_definitions(excavator_mechanics PRIVATE EXC_MECHANICS_SHARED)
target_link_libraries(excavator_mechanics PRIVATE m)
set_target_properties(excavator_mechanics PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

# The FMU: the equations of motion, contact forces and the integrator, over the kinematic maps.
add_library(mechanics_model STATIC attachment.c contact.c ${CMAKE_CURRENT_SOURCE_DIR}/../common/ode_erk.c)
add_dependencies(mechanics_model machine_defaults)
target_include_directories(mechanics_model PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/../common
                                                  ${GENERATED_DIR})
set_target_properties(mechanics_model PROPERTIES POSITION_INDEPENDENT_CODE ON)
add_fmu(NAME Mechanics SOURCES mechanics.c LIBRARIES mechanics_model kinematics_static)
