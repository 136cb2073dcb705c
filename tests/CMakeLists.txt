add_subdirectory(planners)
add_subdirectory(server)
add_subdirectory(clients)
