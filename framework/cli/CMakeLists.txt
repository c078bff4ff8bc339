add_executable(bayesid_cli main.cpp commands.cpp)
set_target_properties(bayesid_cli PROPERTIES OUTPUT_NAME bayesid)
target_link_libraries(bayesid_cli PRIVATE bayesid Boost::program_options bayesid_warnings)
install(TARGETS bayesid_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
