# One folder per module; each adds its GoogleTest binaries with cage_add_test().
add_subdirectory(kg)
add_subdirectory(embeddings)
add_subdirectory(datasets)
add_subdirectory(perception)
add_subdirectory(api)
add_subdirectory(robustness)
add_subdirectory(cases)
