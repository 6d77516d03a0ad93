# One library per tracker, each on the registration core (icp/).
add_subdirectory(common)
add_subdirectory(deform)
add_subdirectory(articulate)
add_subdirectory(hand)
add_subdirectory(face)
