file(GLOB shader_sources RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} CONFIGURE_DEPENDS *.comp)
vkflow_embed_shaders(TARGET vkflow_shaders SOURCES ${shader_sources})
