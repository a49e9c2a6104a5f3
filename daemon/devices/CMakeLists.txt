# shimmercal_devices: device connections (one strand each), the device manager (registry,
# leases, discovery) behind api::DeviceService. Asio is instantiated in device_connection
# and device_manager only.
add_library(shimmercal_devices STATIC
  registry.cpp
  state_files.cpp
  parameter_folder.cpp
  device_connection.cpp
  device_manager.cpp)
target_link_libraries(shimmercal_devices
  PUBLIC shimmercal_api shimmercal_links Boost::headers
  PRIVATE spdlog::spdlog nlohmann_json::nlohmann_json shimmercal_warnings)
