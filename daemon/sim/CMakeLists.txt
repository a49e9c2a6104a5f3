# shimmercal_simhost: emulated Shimmers served over real links (pseudo-terminals, TCP on
# 127.0.0.1) with a control channel. Embeddable in the daemon; the only Asio translation
# unit is emulator_host.cpp.
add_library(shimmercal_simhost STATIC emulator_host.cpp)
target_include_directories(shimmercal_simhost PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(shimmercal_simhost PUBLIC shimmercal_core
  PRIVATE Boost::headers spdlog::spdlog Threads::Threads shimmercal_warnings)

add_executable(shimmer-sim shimmer_sim_main.cpp)
target_link_libraries(shimmer-sim PRIVATE shimmercal_simhost spdlog::spdlog shimmercal_warnings)
target_compile_definitions(shimmer-sim PRIVATE SHIMMERCAL_VERSION="${PROJECT_VERSION}")
install(TARGETS shimmer-sim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
shimmercal_man_page(shimmer-sim 1)
