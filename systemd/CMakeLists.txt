# The service around the programs (docs/operations.md): systemd units, the group from
# sysusers.d, the udev rule and the config file. The service unit names installed paths
# (ExecStart, --config), so it and the config file are written at install time for the prefix
# installed to (install_service.cmake); the rest is copied as it is.
install(CODE "
  set(SHIMMERCAL_SERVICE_SOURCE_DIR \"${CMAKE_CURRENT_SOURCE_DIR}\")
  set(SHIMMERCAL_SERVICE_BINARY_DIR \"${CMAKE_CURRENT_BINARY_DIR}/install\")
  set(SHIMMERCAL_SBINDIR \"${CMAKE_INSTALL_SBINDIR}\")
  set(SHIMMERCAL_SYSCONFDIR \"${CMAKE_INSTALL_SYSCONFDIR}\")
  set(SHIMMERCAL_SYSTEMD_UNIT_DIR \"${SHIMMERCAL_SYSTEMD_UNIT_DIR}\")
")
install(SCRIPT install_service.cmake)
install(FILES shimmercald.socket DESTINATION ${SHIMMERCAL_SYSTEMD_UNIT_DIR})
install(FILES sysusers.conf DESTINATION ${SHIMMERCAL_SYSUSERS_DIR} RENAME shimmercal.conf)
install(FILES 60-shimmercal.rules DESTINATION ${SHIMMERCAL_UDEV_RULES_DIR})

# The documentation: the README and docs/ (without the screenshots, which only the web view of
# the repository shows).
install(FILES ${PROJECT_SOURCE_DIR}/README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR} PATTERN images EXCLUDE)
