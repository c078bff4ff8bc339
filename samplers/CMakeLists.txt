# A folder is a room: every subfolder with a CMakeLists.txt is one component plugin.
file(GLOB children LIST_DIRECTORIES true CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*")
list(SORT children)
foreach(child IN LISTS children)
  if(IS_DIRECTORY "${child}" AND EXISTS "${child}/CMakeLists.txt")
    add_subdirectory("${child}")
  endif()
endforeach()
