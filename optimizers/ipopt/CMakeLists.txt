bayesid_add_plugin(optimizer_ipopt SOURCES ipopt.cpp LIBRARIES PkgConfig::IPOPT)
