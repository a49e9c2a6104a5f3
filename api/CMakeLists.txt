# shimmercal_api: the JSON-RPC 2.0 surface (envelope, dispatcher, method table, schemas,
# errors, OpenRPC, the methods and the service interfaces they call). Depends on core only
# (no Asio): the daemon implements the service interfaces and the transport.
file(GLOB_RECURSE API_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(shimmercal_api STATIC ${API_SOURCES})
target_link_libraries(shimmercal_api PUBLIC shimmercal_core PRIVATE shimmercal_warnings)
