# The planning library. Nothing here includes gRPC or protobuf headers.
# Lower stages never include higher ones:
#   common -> map -> search -> corridor -> trajectory -> solver -> optimize -> pipeline
add_subdirectory(common)
add_subdirectory(map)
add_subdirectory(search)
add_subdirectory(corridor)
add_subdirectory(trajectory)
add_subdirectory(solver)
add_subdirectory(optimize)
add_subdirectory(pipeline)
