add_executable(vkflow_micro_bench micro_bench.cpp)
target_link_libraries(vkflow_micro_bench PRIVATE vkflow_raft vkflow_warnings)

# End-to-end RAFT timing (per stage, per iteration, peak device memory); see README.md.
add_executable(vkflow_raft_bench raft_bench.cpp)
target_link_libraries(vkflow_raft_bench PRIVATE vkflow_raft vkflow_io_static vkflow_warnings)

# Soak and load (many frames, memory sampled; threads against serial); see README.md.
add_executable(vkflow_soak_bench soak_bench.cpp)
target_link_libraries(vkflow_soak_bench PRIVATE vkflow_raft vkflow_warnings)
