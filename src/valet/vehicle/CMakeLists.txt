valet_library(vehicle
  SOURCES command.cc bicycle.cc
  DEPS valet_geometry)

# The serial link to the car's board (docs/vehicle-protocol.md): the portable protocol and the
# POSIX host side with its watchdog.
target_sources(valet_vehicle PRIVATE protocol.cc serial_link.cc)
target_link_libraries(valet_vehicle PUBLIC valet_common Threads::Threads)

valet_test(vehicle_link_test
  SOURCES vehicle_link_test.cc
  DEPS valet_vehicle)
