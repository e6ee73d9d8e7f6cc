file(GLOB shader_sources RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} CONFIGURE_DEPENDS *.comp)
# conv2d_texel: the same kernel reading inputs and weights through uniform texel buffers
# (faster loads on lavapipe); conv2d_oc_lanes: lanes over output channels (uniform input
# loads). Chosen per device and shape in raft/ops.cpp.
vkflow_embed_shaders(TARGET vkflow_shaders SOURCES ${shader_sources}
                     VARIANTS "conv2d_texel|conv2d.comp|-DTEXEL_INPUT=1"
                              "conv2d_oc_lanes|conv2d.comp|-DTEXEL_INPUT=1 -DOC_LANES=1")
