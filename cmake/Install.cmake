# The installed layout (docs/operations.md, "Installing"). Programs, the dashboard, man pages
# and docs go under GNUInstallDirs relative to the prefix. The systemd units, sysusers.d and
# udev files go where this system's systemd looks for them (pkg-config systemd), and the
# units and the config file are written at install time for the prefix being installed to:
# `cmake --install build --prefix /usr` and the Debian package (cpack, prefix /usr) get
# /usr/sbin/shimmercald and /etc/shimmercal, a default /usr/local install gets
# /usr/local/sbin and /usr/local/etc/shimmercal, from the same build.
include(GNUInstallDirs)

find_package(PkgConfig QUIET)
set(shimmercal_systemd_unit_dir "")
set(shimmercal_systemd_root_prefix "")
if(PkgConfig_FOUND)
  pkg_get_variable(shimmercal_systemd_unit_dir systemd systemdsystemunitdir)
  pkg_get_variable(shimmercal_sysusers_dir systemd sysusersdir)
  pkg_get_variable(shimmercal_systemd_root_prefix systemd rootprefix)
  pkg_get_variable(shimmercal_udev_dir udev udevdir)
endif()
# Fallbacks when systemd's pkg-config file is missing: the upstream defaults under the prefix.
if(shimmercal_systemd_unit_dir)
  set(SHIMMERCAL_SYSTEMD_UNIT_DIR "${shimmercal_systemd_unit_dir}" CACHE PATH "Directory for the systemd units")
else()
  set(SHIMMERCAL_SYSTEMD_UNIT_DIR "lib/systemd/system" CACHE PATH "Directory for the systemd units")
endif()
if(NOT shimmercal_sysusers_dir)
  set(shimmercal_sysusers_dir "lib/sysusers.d")
endif()
set(SHIMMERCAL_SYSUSERS_DIR "${shimmercal_sysusers_dir}" CACHE PATH "Directory for sysusers.d files")
if(shimmercal_udev_dir)
  set(shimmercal_udev_rules_dir "${shimmercal_udev_dir}/rules.d")
elseif(shimmercal_systemd_unit_dir)
  # udev's pkg-config file comes with the udev package; systemd's root prefix says the same.
  set(shimmercal_udev_rules_dir "${shimmercal_systemd_root_prefix}/lib/udev/rules.d")
else()
  set(shimmercal_udev_rules_dir "lib/udev/rules.d")
endif()
set(SHIMMERCAL_UDEV_RULES_DIR "${shimmercal_udev_rules_dir}" CACHE PATH "Directory for udev rules")

# shimmercal_man_page(TARGET SECTION): TARGET --print-man-page, generated at build time from
# the program's own tables (the ones --help prints), compressed as Debian wants (gzip -9n:
# no name or time stamp, so the file is reproducible) and installed to man/manSECTION.
function(shimmercal_man_page target section)
  set(dir ${PROJECT_BINARY_DIR}/man)
  set(page ${dir}/${target}.${section})
  add_custom_command(OUTPUT ${page} ${page}.gz
    COMMAND ${CMAKE_COMMAND} -E make_directory ${dir}
    COMMAND $<TARGET_FILE:${target}> --print-man-page > ${page}
    COMMAND gzip -9n -c ${page} > ${page}.gz
    DEPENDS ${target}
    COMMENT "Generating the manual page ${target}(${section})" VERBATIM)
  add_custom_target(man-${target} ALL DEPENDS ${page} ${page}.gz)
  install(FILES ${page}.gz DESTINATION ${CMAKE_INSTALL_MANDIR}/man${section})
endfunction()
