#pragma once
/// \file io.h
/// Mesh readers and writers: OBJ, OFF (with COFF/NOFF/CNOFF variants), PLY (ASCII
/// and binary), STL (ASCII and binary), our own; and scene formats (glTF, FBX,
/// COLLADA, …) through assimp, when the build has it. Polygons are
/// fan-triangulated for the solver; the original faces, OBJ attributes and scenes are
/// kept so that a deformed mesh is written back with the input's vertex order, faces
/// and attributes.

#include <skelarap/mesh.h>

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace skelarap {

namespace detail {
struct ImportedScene;  // an assimp scene and where the solver's vertices sit in it (src/io_scene.cpp)
}

/// File formats, chosen by extension (case-insensitive). Scene: any extension assimp
/// reads other than the four above (.gltf, .glb, .fbx, .dae, .3ds, .blend, …);
/// written as .gltf, .glb, .fbx (ASCII FBX), .dae or .x3d.
enum class MeshFormat { Obj, Off, Ply, Stl, Scene };

/// Whether this build reads and writes the scene formats (it was built with assimp).
bool have_scene_formats();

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
  /// What the reader read past and no writer writes (a PLY file's vertex colours, an OFF
  /// file's face colours), named by write_mesh_notes before a write.
  std::vector<std::string> unkept;
  std::filesystem::path source;              ///< the file it came from
  /// Scene formats: the whole imported scene (node hierarchy, every mesh with its
  /// attributes, materials, skins). `mesh` is its meshes in world coordinates (node
  /// transforms applied), the copies of a vertex on UV or normal seams welded into one;
  /// writing to a scene format puts the positions back into each mesh's own frame and
  /// turns the normals and tangents with the surface. Null for the other formats.
  std::shared_ptr<const detail::ImportedScene> scene;
};

/// Reads a mesh. Throws IoError if the file cannot be opened, InvalidInput naming
/// the file and the line (or byte offset / element for binary files) for malformed
/// content: bad numbers, missing or out-of-range indices, faces of fewer than 3
/// vertices, NaN/Inf coordinates, empty meshes, truncated binary files. A face
/// whose corners are fewer than 3 distinct vertices (no area, no topology: an STL
/// triangle whose corners weld together, `f 1 1 2`) is dropped in every format, with
/// one warning saying how many and where the first was. Scene
/// formats name the mesh and face instead (assimp's own message when it cannot parse
/// the file) and refuse a mesh shown by two nodes (an instance).
MeshFile read_mesh(const std::filesystem::path& path);

/// Winds `file`'s faces one way and facing out (orient_faces, mesh.h): a polygon turns
/// when most of its triangles do, keeping its first corner (the triangles read_mesh makes
/// of it are then the same, turned), with its OBJ texture and normal indices. The normals
/// themselves (`vn`) are kept as read: a note says so where a turned face has them.
/// \throw InvalidInput for a scene (its meshes keep the faces as read: convert it to OBJ,
/// PLY or OFF first).
OrientedFaces orient_mesh_file(MeshFile& file);

/// Writes `file` with the positions replaced by `V` (#V x 3, same vertex count),
/// keeping faces and OBJ attributes. The format follows the extension of `path`
/// (OBJ attributes are written only to OBJ; a scene only to a scene format, where
/// other input gives a scene of one mesh). Scene positions are written in single
/// precision (assimp's). Writes to a temporary file in the
/// same folder and renames it, so a failure never leaves a partial file or
/// overwrites an existing one. Throws InvalidInput when V has non-finite values,
/// IoError when the folder is missing or not writable.
void write_mesh(const std::filesystem::path& path, const MeshFile& file, const Eigen::MatrixX3d& V);

/// Writes a plain triangle mesh (same atomic guarantees).
void write_mesh(const std::filesystem::path& path, const Mesh& mesh);

/// What writing `file` to `path` keeps from a reader of that file, said before writing
/// it (the front ends print these as warnings): COLLADA and FBX come back a vertex per
/// face corner, welded in the order the faces first use them, so a mesh numbered
/// otherwise comes back renumbered (a constraints file of its vertex numbers then
/// selects other vertices); X3D keeps no skin, so a rig is not written. Empty when the
/// file comes back as it is.
std::vector<std::string> write_mesh_notes(const std::filesystem::path& path, const MeshFile& file);

/// Writes a line set (points and segments) as OBJ `v`/`l` lines, atomically; `path` must
/// end in .obj (InvalidInput otherwise). Used to show skeleton points and skeleton edges.
void write_line_set(const std::filesystem::path& path, const Eigen::MatrixX3d& points,
                    const std::vector<Edge>& segments);
/// Whether write_line_set takes `path`'s name (a front end checks it before any work).
bool is_line_set_name(const std::filesystem::path& path);

/// A front end's checks of an output's name before any work, naming it by its role
/// `what`: InvalidInput "<what> <path>: it is written as JSON, so its name must end in
/// .json" (a report, a skeleton, constraints: JSON under .obj replaced a mesh), or "... as
/// an OBJ line set, so its name must end in .obj". A JSON output onto a character device
/// or a pipe (/dev/stdout), written in place, takes any name. An empty path passes (not
/// given).
void check_json_output_name(const std::filesystem::path& path, const std::string& what);
void check_line_set_output_name(const std::filesystem::path& path, const std::string& what);

/// Writes `text` to `path` atomically: to a new temporary file beside it, flushed to the
/// disk (fsync), then renamed into place, so that a reader sees the old file or the whole
/// new one, and a failure (a full disk, a missing folder) leaves the file that was there as
/// it was and no part of the new one. A character device or a pipe already at `path`
/// (/dev/null, /dev/stdout, a FIFO; a link to one) is written in place: a rename would
/// replace the device itself. Throws IoError naming `path` and why: its folder is
/// missing, not a folder or not writable, its name is longer than the folder takes, it is a
/// folder or a block device, or the write failed.
void write_text_file_atomically(const std::filesystem::path& path, const std::string& text);

/// The whole of a front end's own text input (the editor's script), read as the library
/// reads its text inputs: a folder is refused ("<path>: is a directory, not a file", as a
/// constraints or skeleton file is: opened, it reads as empty), and a leading UTF-8 byte
/// order mark is dropped, as the mesh readers skip it. A pipe or a device is read too, up
/// to its end or its first NUL byte, which no text holds ("<path>: not a text file (a NUL
/// byte at byte N)", as for a binary file: /dev/zero was read until the memory ran out).
/// Throws IoError naming `path`.
std::string read_text_input(const std::filesystem::path& path);

/// Throws the InvalidInput that write_mesh would throw for `path`'s name alone (an
/// extension that no writer takes, such as .xyz, or a scene format that assimp reads but
/// skelarap does not write, such as .3ds), so that a front end refuses it before any work.
void check_mesh_output_name(const std::filesystem::path& path);

/// The files that read_mesh(path) reads: `path`, and for glTF (.gltf, .glb) the external
/// buffers and images that it names (its `buffers[].uri` and `images[].uri` other than
/// `data:` URIs), beside it as assimp finds them. Just `path` when it cannot be parsed
/// (read_mesh reports that). A front end refuses an output that is one of them.
std::vector<std::filesystem::path> files_read_by_read_mesh(const std::filesystem::path& path);

/// The files that write_mesh(path, file, ...) creates or replaces: `path`, then the
/// companions that its format's writer puts beside it: a .gltf's buffer (`path` with the
/// extension .bin), a .dae's embedded textures (<stem>_texture_0001.<format>, one per
/// texture of `file`'s scene). write_mesh refuses to put any other file in place.
std::vector<std::filesystem::path> files_written_by_write_mesh(const std::filesystem::path& path,
                                                                const MeshFile& file = MeshFile{});

/// A file that a front end (the CLI, the editor, the Python module) reads or writes, with
/// its role for messages. A companion comes with another file: a .gltf's buffer, read or
/// written with it.
struct RunFile {
  RunFile(std::filesystem::path path, std::string what, std::filesystem::path comes_with = {})
      : path(std::move(path)), what(std::move(what)), comes_with(std::move(comes_with)) {}

  std::filesystem::path path;        ///< empty: not given (the checks skip it)
  std::string what;                  ///< "input mesh", "report", ...; a companion's: its main file's
  std::filesystem::path comes_with;  ///< a companion's main file, else empty

  /// "report r.json", or "o.bin (written with the output mesh o.gltf)".
  std::string as_output() const;
  /// "the input mesh m.off", or "a file that the input mesh m.gltf reads".
  std::string as_input() const;
};

/// `path` and the files that read_mesh(path) reads with it (files_read_by_read_mesh), as
/// inputs in the role `what`; none when `path` is empty.
std::vector<RunFile> mesh_input_files(const std::filesystem::path& path, const std::string& what = "input mesh");
/// `path` and the files that write_mesh(path, file, ...) puts beside it
/// (files_written_by_write_mesh), as outputs in the role `what`; none when `path` is empty.
std::vector<RunFile> mesh_output_files(const std::filesystem::path& path, const std::string& what,
                                       const MeshFile& file = MeshFile{});

/// Throws IoError "<out.as_output()>: ..." when no file could be written at out.path, so
/// that a front end refuses it before the work: its folder is missing, not a folder or not
/// writable, its name is longer than the folder takes, or it is a folder or a block device
/// (the same checks as write_text_file_atomically's).
void check_output_path(const RunFile& out);

/// The checks of a front end's outputs before it does any work: check_output_path for each
/// output, then InvalidInput when an output is one of `inputs` (it would replace a file
/// the run reads) or another output (one would replace the other), by same_file, naming
/// both files and their roles: "output mesh a.off is the input mesh ./a.off: an output may
/// not replace an input; give another file name". Entries with an empty path are skipped.
void check_run_files(const std::vector<RunFile>& inputs, const std::vector<RunFile>& outputs);

/// The outputs of one run as a whole: all of them are written, or none. Name each file
/// with will_write() before writing it: a file already there is kept aside (a hard link
/// to it, or a copy, under a hidden name beside it). commit() after the last write drops
/// what was kept; without it (a later output failed, and its exception leaves the
/// scope), the destructor removes the files written and puts the kept ones back as they
/// were. The files themselves are still written atomically, each one at once. A character
/// device or a pipe (/dev/stdout) is written in place and cannot be taken back: it is left
/// as it is.
class OutputTransaction {
 public:
  OutputTransaction() = default;
  OutputTransaction(const OutputTransaction&) = delete;
  OutputTransaction& operator=(const OutputTransaction&) = delete;
  ~OutputTransaction();

  /// Keeps what is at `path` (nothing, or a file) so that it can be put back; returns
  /// `path`. Throws IoError naming `path` when it is a folder or cannot be kept.
  const std::filesystem::path& will_write(const std::filesystem::path& path);
  void will_write(const std::vector<std::filesystem::path>& paths);
  /// Creates `folder` and its missing parents; those it made are removed on a rollback.
  void create_folders(const std::filesystem::path& folder);
  /// Every output is written: keep them, drop the old files.
  void commit();
  /// Takes the outputs back now, as the destructor would without commit(). Returns
  /// whether that removed or put back a file or a folder: false when nothing named was
  /// written (each write failed, or went in place to a device), so that a message can say
  /// what it did.
  bool roll_back();

 private:
  struct Kept {
    std::filesystem::path path, copy;  ///< copy empty: there was no file at `path`
    bool in_place = false;             ///< a device or a pipe: nothing to remove or put back
  };
  std::vector<Kept> kept_;
  std::vector<std::filesystem::path> created_folders_;
  bool committed_ = false;
};

/// `bytes` as valid UTF-8, for JSON (which holds only Unicode text) and other reports:
/// each byte that is not part of a well-formed UTF-8 sequence becomes the four characters
/// \xNN (lowercase hex, as the shell's $'...' writes it), so that a file name in
/// another encoding (Latin-1 `sk\xe9l.json`) stays recognisable instead of failing the
/// whole report. Valid UTF-8 comes back unchanged.
std::string valid_utf8(std::string_view bytes);
/// Each of `texts` as valid_utf8 (a report's warnings, which name files).
std::vector<std::string> valid_utf8(const std::vector<std::string>& texts);

/// Whether two paths name one file: an existing file by identity, else by canonical
/// name. The front ends refuse an output that would replace one of their inputs.
bool same_file(const std::filesystem::path& a, const std::filesystem::path& b);

/// The path's extension in lowercase, with the dot (".obj"; "" when it has none).
std::string lowercase_extension(const std::filesystem::path& path);

/// The bones of a rigged scene and their vertices, for the constraints' bone selectors.
struct SkinWeights {
  struct Bone {
    std::string name;
    Eigen::Vector3d origin;                        ///< bind-pose origin, coordinates of MeshFile::mesh
    std::vector<std::pair<int, double>> weights;   ///< (vertex of MeshFile::mesh, weight), the largest over its copies
    /// The vertices bound by at least min_weight, ascending.
    std::vector<int> vertices_bound(double min_weight) const;
  };
  std::vector<Bone> bones;  ///< empty: no rig
  const Bone* find(const std::string& name) const;
};

/// The skin of `file` (empty unless it is a scene whose meshes have bones).
SkinWeights skin_weights(const MeshFile& file);

}  // namespace skelarap
