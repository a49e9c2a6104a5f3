# shimmercal_mqtt: the lab's MQTT broker link (libmosquitto driven by the daemon's event loop,
# mqtt_link.cpp, the only unit that instantiates Asio's descriptor for it) and the bridge that
# maps the daemon's state to the lab's topics (lab_bridge.cpp). docs/lab.md.
add_library(shimmercal_mqtt STATIC mqtt_link.cpp lab_bridge.cpp)
target_link_libraries(shimmercal_mqtt
  PUBLIC shimmercal_server shimmercal_api
  PRIVATE PkgConfig::LIBMOSQUITTO OpenSSL::SSL spdlog::spdlog shimmercal_warnings)
