add_executable(bayesid_cli main.cpp commands.cpp fit.cpp plugins.cpp simulate.cpp study.cpp plot.cpp check.cpp robot.cpp online.cpp)
# EXPORT_NAME: out-of-tree projects get the installed CLI as the imported target bayesid::cli.
set_target_properties(bayesid_cli PROPERTIES OUTPUT_NAME bayesid EXPORT_NAME cli)
target_link_libraries(bayesid_cli PRIVATE bayesid bayesid_rbd Boost::program_options bayesid_warnings)
install(TARGETS bayesid_cli EXPORT bayesidTargets RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
