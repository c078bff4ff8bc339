bayesid_add_plugin(model_rff SOURCES rff.cpp trig.cpp LIBRARIES bayesid_rbd)
# glibc's vector math library (trig.cpp: cos and sin 4 angles a call); scalar without it.
find_library(BAYESID_LIBMVEC mvec)
if(BAYESID_LIBMVEC AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  target_compile_definitions(model_rff PRIVATE BAYESID_HAVE_LIBMVEC)
  target_link_libraries(model_rff PRIVATE ${BAYESID_LIBMVEC})
endif()
