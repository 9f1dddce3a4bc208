// Mesh connectivity from F alone: edges, face adjacency across edges, boundary loops,
// edge-connected components, and the manifold / duplicate / degenerate checks validate.h uses.
// Every function tolerates broken input (non-manifold edges, repeated corners) and reports it
// instead of assuming it away.
#pragma once

#include <Eigen/Core>
#include <array>
#include <vector>

namespace dragd3d {

/// The undirected edges of F: E #E×2 (E(e,0) < E(e,1)), sorted; edge_faces[e] lists every face
/// that contains edge e (2 on an interior manifold edge, 1 on the boundary, >2 non-manifold).
/// Faces with a repeated corner contribute only their proper edges.
struct EdgeTopology {
  Eigen::MatrixXi E;
  std::vector<std::vector<int>> edge_faces;
  Eigen::MatrixXi FE;  ///< #F×3: FE(f,k) = edge between corners k and (k+1)%3, -1 if degenerate
};

/// Builds the edge topology of F (#F×3). O(#F log #F).
EdgeTopology edge_topology(const Eigen::MatrixXi& F);

/// Face adjacency across edges: TT #F×3, TT(f,k) = the face across the edge from corner k to
/// corner (k+1)%3, or -1 on a boundary, degenerate or non-manifold edge (more than 2 faces).
Eigen::MatrixXi face_adjacency(const Eigen::MatrixXi& F);

/// Every face sharing an edge with face f, non-manifold edges included (sorted, unique).
std::vector<std::vector<int>> face_neighbours(const Eigen::MatrixXi& F);

/// Edge-connected components: returns #F labels 0..count-1 (ordered by first face), and the
/// number of components in `count`.
Eigen::VectorXi connected_components(const Eigen::MatrixXi& F, int* count);

/// Boundary loops: each an ordered list of vertex indices along boundary edges (edges with
/// exactly one face), following each face's orientation. Loops through a vertex with several
/// boundary fans are split there.
std::vector<std::vector<int>> boundary_loops(const Eigen::MatrixXi& F);

/// Edges shared by more than two faces (indices into edge_topology(F).E, as vertex pairs).
std::vector<std::array<int, 2>> non_manifold_edges(const Eigen::MatrixXi& F);

/// Vertices whose incident faces do not form one fan (a disc or a half-disc): e.g. the tip
/// shared by two cones. `num_vertices` = #V. Sorted.
std::vector<int> non_manifold_vertices(const Eigen::MatrixXi& F, int num_vertices);

/// Groups of vertices at bit-identical positions (each group sorted, groups by first index).
std::vector<std::vector<int>> duplicate_vertices(const Eigen::MatrixXd& V);

/// Faces with the same vertex set as an earlier face (either orientation): pairs (earlier, later).
std::vector<std::array<int, 2>> duplicate_faces(const Eigen::MatrixXi& F);

/// Faces whose area is zero relative to their size: |(b−a)×(c−a)| ≤ rel_tol·(longest edge)²,
/// repeated corners included (scale-invariant). Faces with non-finite corners are not listed.
std::vector<int> zero_area_faces(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F,
                                 double rel_tol = 1e-12);

/// Vertices with a NaN or infinite coordinate.
std::vector<int> non_finite_vertices(const Eigen::MatrixXd& V);

/// Vertices no face refers to.
std::vector<int> unreferenced_vertices(const Eigen::MatrixXi& F, int num_vertices);

/// Vertex-connected components (over shared faces, so two faces meeting at one vertex are one):
/// the label 0, 1, ... of each of the `n` vertices, numbered in vertex order; a vertex in no face
/// is a component of its own. What makes a Laplacian singular (one null vector per component).
std::vector<int> vertex_components(const Eigen::MatrixXi& F, int n);

}  // namespace dragd3d
