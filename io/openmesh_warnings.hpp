#pragma once
/// @brief Brackets for OpenMesh's headers. Its PropertyT<T>::push_back() value-initialises a
/// VectorT whose default constructor leaves it uninitialised, and GCC 12 reports that at every
/// add_vertex() (-Wmaybe-uninitialized) of every file using a mesh. The warning belongs to
/// OpenMesh, so it is silenced for its headers only (the pragma state at the template's
/// definition is what GCC consults):
///
///     VSCAN_OPENMESH_BEGIN
///     #include <OpenMesh/...>
///     VSCAN_OPENMESH_END
#if defined(__GNUC__) && !defined(__clang__)
#define VSCAN_OPENMESH_BEGIN \
    _Pragma("GCC diagnostic push") _Pragma("GCC diagnostic ignored \"-Wmaybe-uninitialized\"")
#define VSCAN_OPENMESH_END _Pragma("GCC diagnostic pop")
#else
#define VSCAN_OPENMESH_BEGIN
#define VSCAN_OPENMESH_END
#endif
