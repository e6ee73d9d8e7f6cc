file(GLOB shader_sources RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} CONFIGURE_DEPENDS *.comp)
# conv2d_texel: the same kernel reading inputs and weights through uniform texel buffers
# (3-5x faster loads on lavapipe); chosen per device and tensor size in raft/ops.cpp.
vkflow_embed_shaders(TARGET vkflow_shaders SOURCES ${shader_sources}
                     VARIANTS "conv2d_texel|conv2d.comp|-DTEXEL_INPUT=1")
