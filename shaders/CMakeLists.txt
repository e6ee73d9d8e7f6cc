file(GLOB shader_sources RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} CONFIGURE_DEPENDS *.comp)
# winograd.comp is three kernels, one per STAGE define, the transforms one per kernel shape;
# it has no variant without them.
list(REMOVE_ITEM shader_sources winograd.comp)
set(winograd_variants "")
list(APPEND winograd_variants "winograd_gemm|winograd.comp|-DSTAGE_GEMM=1"
     "winograd_gemm_texel|winograd.comp|-DSTAGE_GEMM=1 -DTEXEL_INPUT=1"
     "winograd_gemm_texel_shuffle|winograd.comp|-DSTAGE_GEMM=1 -DTEXEL_INPUT=1 -DSHUFFLE_WEIGHTS=1")
foreach(stage input output)
  string(TOUPPER ${stage} upper)
  foreach(kernel 3x3 1x5 5x1)
    string(REPLACE "x" ";" k ${kernel})
    list(GET k 0 ky)
    list(GET k 1 kx)
    set(defs "-DSTAGE_${upper}=1 -DWINOGRAD_KY=${ky} -DWINOGRAD_KX=${kx}")
    list(APPEND winograd_variants "winograd_${stage}_${kernel}|winograd.comp|${defs}"
         "winograd_${stage}_${kernel}_texel|winograd.comp|${defs} -DTEXEL_INPUT=1")
    if(stage STREQUAL "output")
      list(APPEND winograd_variants
           "winograd_${stage}_${kernel}_half|winograd.comp|${defs} -DHALF_STORAGE=1"
           "winograd_${stage}_${kernel}_texel_half|winograd.comp|${defs} -DTEXEL_INPUT=1 -DHALF_STORAGE=1")
    endif()
  endforeach()
endforeach()
# A 3x3 stride-2 conv runs as a 3x3 stride-1 one over the four phases of its input: only the
# input transform differs.
list(APPEND winograd_variants
     "winograd_input_3x3_s2|winograd.comp|-DSTAGE_INPUT=1 -DWINOGRAD_KY=3 -DWINOGRAD_KX=3 -DPOLYPHASE=1"
     "winograd_input_3x3_s2_texel|winograd.comp|-DSTAGE_INPUT=1 -DWINOGRAD_KY=3 -DWINOGRAD_KX=3 -DPOLYPHASE=1 -DTEXEL_INPUT=1")
# *_texel: the same kernel reading its large inputs through uniform texel buffers (faster
# loads on lavapipe; corr_lookup_texel reads the volume levels, or the features as vec4
# channel blocks); correlation_packed: the volume from vec4 channel blocks, by row ranges;
# *_half: 16-bit outputs (Precision::kFp16: the volume pyramid, the encoders' temporaries);
# conv2d_oc_lanes: lanes over output channels (uniform input loads); winograd_gemm_texel_shuffle:
# weights loaded once per subgroup and exchanged by subgroupShuffle (CPU devices);
# correlation_packed_shuffle: the same for the volume's rows.
# Chosen per device and shape in raft/ops.cpp.
vkflow_embed_shaders(TARGET vkflow_shaders SOURCES ${shader_sources}
                     VARIANTS "conv2d_texel|conv2d.comp|-DTEXEL_INPUT=1"
                              "conv2d_oc_lanes|conv2d.comp|-DTEXEL_INPUT=1 -DOC_LANES=1"
                              "conv2d_half|conv2d.comp|-DHALF_STORAGE=1"
                              "conv2d_texel_half|conv2d.comp|-DTEXEL_INPUT=1 -DHALF_STORAGE=1"
                              "conv2d_oc_lanes_half|conv2d.comp|-DTEXEL_INPUT=1 -DOC_LANES=1 -DHALF_STORAGE=1"
                              "corr_lookup_texel|corr_lookup.comp|-DTEXEL_INPUT=1"
                              "correlation_packed|correlation.comp|-DPACKED_FEATURES=1"
                              "correlation_packed_half|correlation.comp|-DPACKED_FEATURES=1 -DHALF_STORAGE=1"
                              "correlation_packed_shuffle|correlation.comp|-DPACKED_FEATURES=1 -DSHUFFLE_ROWS=1"
                              "correlation_packed_shuffle_half|correlation.comp|-DPACKED_FEATURES=1 -DSHUFFLE_ROWS=1 -DHALF_STORAGE=1"
                              "avg_pool_texel|avg_pool.comp|-DTEXEL_INPUT=1"
                              "avg_pool_texel_half|avg_pool.comp|-DTEXEL_INPUT=1 -DHALF_STORAGE=1"
                              "channel_blocks_texel|channel_blocks.comp|-DTEXEL_INPUT=1"
                              "pointwise_texel|pointwise.comp|-DTEXEL_INPUT=1"
                              "pointwise_texel_half|pointwise.comp|-DTEXEL_INPUT=1 -DHALF_STORAGE=1"
                              "instance_norm_texel|instance_norm.comp|-DTEXEL_INPUT=1"
                              "instance_norm_half|instance_norm.comp|-DHALF_STORAGE=1"
                              "instance_norm_texel_half|instance_norm.comp|-DTEXEL_INPUT=1 -DHALF_STORAGE=1"
                              ${winograd_variants})
