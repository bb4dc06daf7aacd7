# The Controller FMU: sampled nonlinear PID per actuator (controller.c).
add_fmu(NAME Controller SOURCES controller.c)
