# bayesid_add_plugin(<target> SOURCES <src>... [LIBRARIES <lib>...] [OUTPUT_DIRECTORY <dir>] [NO_INSTALL])
#
# A bayesid plugin: a MODULE library with hidden visibility that links the SDK and
# exports one symbol (BAYESID_PLUGIN). The file is named bayesid_<target>.so. In the
# bayesid tree it lands in the build tree's lib/bayesid/plugins and is installed to
# PREFIX/lib/bayesid/plugins; out of tree it lands in the current binary folder and
# `cmake --install` puts it into <prefix>/lib/bayesid/plugins (NO_INSTALL: no install rule).
function(bayesid_add_plugin target)
  cmake_parse_arguments(ARG "NO_INSTALL" "OUTPUT_DIRECTORY" "SOURCES;LIBRARIES" ${ARGN})
  add_library(${target} MODULE ${ARG_SOURCES})
  if(TARGET bayesid::sdk)
    if(NOT TARGET fmt::fmt OR NOT TARGET Boost::headers)
      message(FATAL_ERROR "bayesid_add_plugin(${target}): a plugin needs fmt and Boost's headers "
                          "(Debian: libfmt-dev libboost-dev), which find_package(bayesid) did not find")
    endif()
    target_link_libraries(${target} PRIVATE bayesid::sdk ${ARG_LIBRARIES})
  else()
    target_link_libraries(${target} PRIVATE bayesid ${ARG_LIBRARIES})
  endif()
  if(TARGET bayesid_warnings)
    target_link_libraries(${target} PRIVATE bayesid_warnings)
  endif()
  set_target_properties(${target} PROPERTIES
    PREFIX ""
    OUTPUT_NAME "bayesid_${target}"
    CXX_VISIBILITY_PRESET hidden
    VISIBILITY_INLINES_HIDDEN ON
    CXX_STANDARD 20
    CXX_STANDARD_REQUIRED ON)
  if(ARG_OUTPUT_DIRECTORY)
    set_target_properties(${target} PROPERTIES LIBRARY_OUTPUT_DIRECTORY "${ARG_OUTPUT_DIRECTORY}")
  elseif(DEFINED BAYESID_BUILD_PLUGIN_DIR)
    set_target_properties(${target} PROPERTIES LIBRARY_OUTPUT_DIRECTORY "${BAYESID_BUILD_PLUGIN_DIR}")
    if(TARGET bayesid_all_plugins)
      add_dependencies(bayesid_all_plugins ${target})
    endif()
  else()
    set_target_properties(${target} PROPERTIES LIBRARY_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}")
  endif()
  # Installed into <prefix>/lib/bayesid/plugins. In the bayesid tree libbayesid.so is two
  # folders up ($ORIGIN/../..); out of tree also bayesid's own library folder, so the
  # plugin finds libbayesid.so whatever prefix it is installed into.
  if(NOT ARG_NO_INSTALL)
    if(DEFINED BAYESID_PLUGIN_DIR)
      set_target_properties(${target} PROPERTIES INSTALL_RPATH "$ORIGIN/../..")
      install(TARGETS ${target} LIBRARY DESTINATION "${BAYESID_PLUGIN_DIR}")
    elseif(DEFINED bayesid_PLUGIN_INSTALL_DIR)
      set_target_properties(${target} PROPERTIES INSTALL_RPATH "$ORIGIN/../..;${bayesid_LIBRARY_DIR}")
      install(TARGETS ${target} LIBRARY DESTINATION "${bayesid_PLUGIN_INSTALL_DIR}")
    endif()
  endif()
endfunction()
