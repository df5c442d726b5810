#pragma once
/// \file io.h
/// Mesh readers and writers: OBJ, OFF (with COFF/NOFF/CNOFF variants), PLY (ASCII
/// and binary), STL (ASCII and binary). Polygons are fan-triangulated for the
/// solver; the original faces and OBJ attributes are kept so that a deformed mesh
/// is written back with the input's vertex order and faces.

#include <skelarap/mesh.h>

#include <filesystem>
#include <string>
#include <vector>

namespace skelarap {

/// File formats, chosen by extension (case-insensitive).
enum class MeshFormat { Obj, Off, Ply, Stl };

/// Format for a path from its extension. Throws InvalidInput for an unknown extension.
MeshFormat mesh_format_from_path(const std::filesystem::path& path);

/// A mesh as read from a file: the triangle mesh for the solver plus what is needed
/// to write it back as it was (positions changed, the rest kept).
struct MeshFile {
  Mesh mesh;                                 ///< triangulated mesh (V as read, or welded for STL)
  std::vector<std::vector<int>> polygons;    ///< original faces (vertex indices), in file order
  std::vector<int> triangle_polygon;         ///< #F: the polygon each triangle came from
  // OBJ attributes, carried through unchanged (empty when absent).
  std::vector<Eigen::Vector3d> texcoords;    ///< `vt` lines (u v [w]; missing w = 0)
  std::vector<int> texcoord_dims;            ///< number of components written per `vt` (1 to 3, as read)
  std::vector<Eigen::Vector3d> normals;      ///< `vn` lines
  std::vector<std::vector<int>> polygon_texcoords;  ///< per polygon corner, -1 when absent
  std::vector<std::vector<int>> polygon_normals;    ///< per polygon corner, -1 when absent
  /// An OBJ line kept verbatim (mtllib, usemtl, o, g, s) and written back before
  /// polygon `before_polygon`, so that groups and materials survive a round trip.
  struct ObjStatement {
    int before_polygon = 0;
    std::string text;
  };
  std::vector<ObjStatement> obj_statements;
  std::vector<std::string> warnings;         ///< non-fatal notes (welded vertices, skipped lines)
  std::filesystem::path source;              ///< the file it came from
};

/// Reads a mesh. Throws IoError if the file cannot be opened, InvalidInput naming
/// the file and the line (or byte offset / element for binary files) for malformed
/// content: bad numbers, missing or out-of-range indices, faces of fewer than 3
/// vertices, NaN/Inf coordinates, empty meshes, truncated binary files.
MeshFile read_mesh(const std::filesystem::path& path);

/// Writes `file` with the positions replaced by `V` (#V x 3, same vertex count),
/// keeping faces and OBJ attributes. The format follows the extension of `path`
/// (OBJ attributes are written only to OBJ). Writes to a temporary file in the
/// same folder and renames it, so a failure never leaves a partial file or
/// overwrites an existing one. Throws InvalidInput when V has non-finite values,
/// IoError when the folder is missing or not writable.
void write_mesh(const std::filesystem::path& path, const MeshFile& file, const Eigen::MatrixX3d& V);

/// Writes a plain triangle mesh (same atomic guarantees).
void write_mesh(const std::filesystem::path& path, const Mesh& mesh);

/// Writes a line set (points and segments) as OBJ `v`/`l` lines, atomically.
/// Used to show skeleton points and skeleton edges.
void write_line_set(const std::filesystem::path& path, const Eigen::MatrixX3d& points,
                    const std::vector<Edge>& segments);

/// Writes `text` to `path` atomically (temporary file + rename). Throws IoError.
void write_text_file_atomically(const std::filesystem::path& path, const std::string& text);

}  // namespace skelarap
