# The Python package (docs/embedding.md): the native module _bayesid (pybind11) and the
# pure-Python layer, laid out in BUILD/python/bayesid so that PYTHONPATH=BUILD/python
# imports it from the build tree; installed into BAYESID_PYTHON_INSTALL_DIR.
# Debian's Python (/usr/bin/python3) by default: its python3-numpy and python3-pytest.
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(Python 3.9 COMPONENTS Interpreter Development.Module)
find_package(pybind11 2.6 CONFIG)
if(NOT Python_FOUND OR NOT pybind11_FOUND)
  message(STATUS "bayesid: no Python package (needs pybind11-dev and python3-dev)")
  return()
endif()

set(BAYESID_PYTHON_BUILD_DIR "${PROJECT_BINARY_DIR}/python" CACHE INTERNAL "")
set(BAYESID_PYTHON_INSTALL_DIR "${CMAKE_INSTALL_LIBDIR}/python3/dist-packages" CACHE STRING
    "where `cmake --install` puts the bayesid package, relative to the prefix (Debian's layout)")
set(BAYESID_PYTHON_EXECUTABLE "${Python_EXECUTABLE}" CACHE INTERNAL "")

pybind11_add_module(_bayesid MODULE module.cpp)
target_link_libraries(_bayesid PRIVATE bayesid)
set_target_properties(_bayesid PROPERTIES
  LIBRARY_OUTPUT_DIRECTORY "${BAYESID_PYTHON_BUILD_DIR}/bayesid"
  # installed: PREFIX/lib/python3/dist-packages/bayesid → PREFIX/lib
  INSTALL_RPATH "$ORIGIN/../../..")
foreach(file __init__.py __init__.pyi py.typed)
  configure_file(bayesid/${file} "${BAYESID_PYTHON_BUILD_DIR}/bayesid/${file}" COPYONLY)
endforeach()
install(TARGETS _bayesid LIBRARY DESTINATION "${BAYESID_PYTHON_INSTALL_DIR}/bayesid")
install(FILES bayesid/__init__.py bayesid/__init__.pyi bayesid/py.typed
        DESTINATION "${BAYESID_PYTHON_INSTALL_DIR}/bayesid")
