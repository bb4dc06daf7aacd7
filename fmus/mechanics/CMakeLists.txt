# Equations of motion of the attachment: a shared library for the Python side (cosim.dynamics).
add_library(excavator_mechanics SHARED attachment.c ${CMAKE_CURRENT_SOURCE_DIR}/../common/kinematics.c)
add_dependencies(excavator_mechanics machine_defaults)
target_include_directories(excavator_mechanics PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../common ${GENERATED_DIR})
target_compile_definitions(excavator_mechanics PRIVATE EXC_MECHANICS_SHARED)
target_link_libraries(excavator_mechanics PRIVATE m)
set_target_properties(excavator_mechanics PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
