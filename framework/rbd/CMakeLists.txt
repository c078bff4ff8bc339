# libbayesid_rbd: rigid-body dynamics of serial chains from URDF (regressors, base
# parameters, bundled robots). The framework core does not depend on it; the CLI's
# `robot` command and the arm generator do.
add_library(bayesid_rbd SHARED chain.cpp differentiator.cpp)
add_library(bayesid::rbd ALIAS bayesid_rbd)
set_target_properties(bayesid_rbd PROPERTIES EXPORT_NAME rbd VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR})
target_link_libraries(bayesid_rbd PUBLIC bayesid PRIVATE PkgConfig::URDFDOM ${CMAKE_DL_LIBS} bayesid_warnings)
install(TARGETS bayesid_rbd EXPORT bayesidTargets LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})

# The bundled robots: share/bayesid/robots in the build tree (beside build/lib, where
# robot_folder() looks) and in the installation.
file(GLOB robots CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/robots/*.urdf")
foreach(robot IN LISTS robots)
  get_filename_component(stem "${robot}" NAME)
  configure_file("${robot}" "${PROJECT_BINARY_DIR}/share/bayesid/robots/${stem}" COPYONLY)
endforeach()
install(FILES ${robots} DESTINATION ${CMAKE_INSTALL_DATADIR}/bayesid/robots)
