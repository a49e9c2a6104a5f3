# shimmercal_calibration: the calibration service (runs of core/procedure on the devices'
# sample sinks, app parameters, recordings) behind api::CalibrationService. Asio (a timer and
# posts) is instantiated in calibration_manager.cpp only.
add_library(shimmercal_calibration STATIC calibration_manager.cpp)
target_link_libraries(shimmercal_calibration
  PUBLIC shimmercal_api shimmercal_devices Boost::headers
  PRIVATE spdlog::spdlog nlohmann_json::nlohmann_json shimmercal_warnings)
