# shimmercal_storage: persistent state in SQLite files (the calibration history). No Asio:
# the daemon and the offline CLI both link it.
add_library(shimmercal_storage STATIC history_store.cpp)
target_link_libraries(shimmercal_storage PUBLIC shimmercal_api PRIVATE SQLite::SQLite3 shimmercal_warnings)
