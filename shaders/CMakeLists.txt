file(GLOB shader_sources RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} CONFIGURE_DEPENDS *.comp)
# winograd.comp is three kernels, one per STAGE define; it has no variant without one.
list(REMOVE_ITEM shader_sources winograd.comp)
set(winograd_variants "")
foreach(stage input gemm output)
  string(TOUPPER ${stage} upper)
  list(APPEND winograd_variants "winograd_${stage}|winograd.comp|-DSTAGE_${upper}=1"
       "winograd_${stage}_texel|winograd.comp|-DSTAGE_${upper}=1 -DTEXEL_INPUT=1")
endforeach()
# *_texel: the same kernel reading its large inputs through uniform texel buffers (faster
# loads on lavapipe); corr_lookup_packed: on-the-fly lookup from vec4-packed features;
# conv2d_oc_lanes: lanes over output channels (uniform input loads).
# Chosen per device and shape in raft/ops.cpp.
vkflow_embed_shaders(TARGET vkflow_shaders SOURCES ${shader_sources}
                     VARIANTS "conv2d_texel|conv2d.comp|-DTEXEL_INPUT=1"
                              "conv2d_oc_lanes|conv2d.comp|-DTEXEL_INPUT=1 -DOC_LANES=1"
                              "corr_lookup_packed|corr_lookup.comp|-DPACKED_FEATURES=1"
                              ${winograd_variants})
