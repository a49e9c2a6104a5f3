# The Debian package (docs/operations.md, "The Debian package"): `cpack -G DEB` in the build
# directory packs what `cmake --install` lays out, installed to the prefix /usr, with the
# maintainer scripts and conffiles of packaging/debian and dependencies from dpkg-shlibdeps.
set(SHIMMERCAL_PACKAGE_MAINTAINER "shimmercal maintainers <maintainers@shimmercal.example>"
  CACHE STRING "Maintainer field of the Debian package")

# The Debian changelog and copyright every package carries in /usr/share/doc/shimmercal
# (a native package: changelog.gz). Compressed like the man pages (gzip -9n).
set(shimmercal_changelog_gz ${PROJECT_BINARY_DIR}/packaging/changelog.gz)
add_custom_command(OUTPUT ${shimmercal_changelog_gz}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${PROJECT_BINARY_DIR}/packaging
  COMMAND gzip -9n -c ${PROJECT_SOURCE_DIR}/packaging/debian/changelog > ${shimmercal_changelog_gz}
  DEPENDS ${PROJECT_SOURCE_DIR}/packaging/debian/changelog VERBATIM)
add_custom_target(package-changelog ALL DEPENDS ${shimmercal_changelog_gz})
install(FILES ${shimmercal_changelog_gz} ${PROJECT_SOURCE_DIR}/packaging/debian/copyright
  DESTINATION ${CMAKE_INSTALL_DOCDIR})

# cpack (and `ninja install`) install what is built instead of building every target first:
# the package test runs cpack from inside the suite, and the programs, man pages and changelog
# it packs are its build dependencies (tests/integration/CMakeLists.txt).
set(CMAKE_SKIP_INSTALL_ALL_DEPENDENCY TRUE)

set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME shimmercal)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_CONTACT "${SHIMMERCAL_PACKAGE_MAINTAINER}")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
# Debian's file name (shimmercal_0.1.0_amd64.deb) and the architecture dpkg reports.
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_MAINTAINER "${SHIMMERCAL_PACKAGE_MAINTAINER}")
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "calibration service for Shimmer wearable IMUs")
# The extended description (CPack puts the summary above it).
set(CPACK_DEBIAN_PACKAGE_DESCRIPTION "shimmercald owns the serial and Bluetooth links to the Shimmer2r and Shimmer3
sensors of a lab, runs the guided calibration procedures of the Shimmer
manual (accelerometers, gyroscope, magnetometer), solves them with the
Shimmer method and a best-estimate method with uncertainty, writes the
parameters to the devices and keeps every run in a SQLite history.
.
It serves a JSON-RPC 2.0 API over HTTP and WebSocket and a browser
dashboard, runs as a hardened systemd service, and comes with shimmercal,
the offline command line, and shimmer-sim, an emulator of the devices.")
# Library dependencies from the binaries (dpkg-shlibdeps), plus what the maintainer scripts
# and the unit use: systemd-sysusers (as dh_installsysusers' dependency), deb-systemd-helper.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "systemd | systemd-standalone-sysusers | systemd-sysusers, init-system-helpers (>= 1.54~)")
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "bluez")
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "sqlite3")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
  ${PROJECT_SOURCE_DIR}/packaging/debian/postinst
  ${PROJECT_SOURCE_DIR}/packaging/debian/prerm
  ${PROJECT_SOURCE_DIR}/packaging/debian/postrm
  ${PROJECT_SOURCE_DIR}/packaging/debian/conffiles)
# Maintainer scripts 0755, conffiles 0644, whatever the checkout's modes are.
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)
# Installed binaries are stripped (the build's keep their line tables for backtraces).
set(CPACK_STRIP_FILES ON)
include(CPack)
