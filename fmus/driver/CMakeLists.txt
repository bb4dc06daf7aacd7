# The C driver (driver.c): the master's scheme without Python, for bench/master.py and
# tests/test_driver.py. It links the master's own step loop (excavator_coupling), so that the
# coupled FMUs' exchanges are one code for both.
add_executable(excavator_driver driver.c)
target_include_directories(excavator_driver PRIVATE ${FMU_COMMON_DIR} ${FMU_COMMON_DIR}/fmi2)
target_link_libraries(excavator_driver PRIVATE excavator_coupling m ${CMAKE_DL_LIBS})
set_target_properties(excavator_driver PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
