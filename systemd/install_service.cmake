# Runs at install time (cmake --install, cpack): writes shimmercald.service and installs it
# with the config file, for the prefix being installed to. The SHIMMERCAL_* variables come
# from systemd/CMakeLists.txt; CMAKE_INSTALL_PREFIX and DESTDIR are the install's own.
set(prefix "${CMAKE_INSTALL_PREFIX}")

function(shimmercal_under_prefix out dir)
  if(IS_ABSOLUTE "${dir}")
    set(${out} "${dir}" PARENT_SCOPE)
  else()
    set(${out} "${prefix}/${dir}" PARENT_SCOPE)
  endif()
endfunction()

# GNUInstallDirs' rule for SYSCONFDIR, applied to the install-time prefix: /usr -> /etc,
# /opt/NAME -> /etc/opt/NAME, anything else -> PREFIX/etc.
if(IS_ABSOLUTE "${SHIMMERCAL_SYSCONFDIR}")
  set(sysconfdir "${SHIMMERCAL_SYSCONFDIR}")
elseif(prefix STREQUAL "/usr" OR prefix STREQUAL "/usr/")
  set(sysconfdir "/etc")
elseif(prefix MATCHES "^/opt/")
  set(sysconfdir "/etc${prefix}")
else()
  set(sysconfdir "${prefix}/${SHIMMERCAL_SYSCONFDIR}")
endif()
shimmercal_under_prefix(sbindir "${SHIMMERCAL_SBINDIR}")
shimmercal_under_prefix(unitdir "${SHIMMERCAL_SYSTEMD_UNIT_DIR}")

set(SHIMMERCALD_PATH "${sbindir}/shimmercald")
set(SHIMMERCALD_CONFIG "${sysconfdir}/shimmercal/shimmercald.conf")
# One directory per destination, so that installs of one build to several places at once
# (the package test does) never copy each other's unit.
string(MD5 destination "$ENV{DESTDIR}|${prefix}")
set(generated "${SHIMMERCAL_SERVICE_BINARY_DIR}/${destination}/shimmercald.service")
configure_file("${SHIMMERCAL_SERVICE_SOURCE_DIR}/shimmercald.service.in" "${generated}" @ONLY)
file(INSTALL DESTINATION "${unitdir}" TYPE FILE FILES "${generated}")
file(INSTALL DESTINATION "${sysconfdir}/shimmercal" TYPE FILE FILES "${SHIMMERCAL_SERVICE_SOURCE_DIR}/shimmercald.conf")
