# The daemon side (I/O). Each area is a subdirectory with its own library; the shimmercald
# executable links them. Add one add_subdirectory line per area.
add_subdirectory(links)
add_subdirectory(sim)
add_subdirectory(devices)
