// osd_limit_tangents: OpenSubdiv's limit positions and limit tangents of the level-L vertices
// of an OBJ (faces and vertices only; no tags), for tests/subdiv/data/make_osd_tangents.py.
//   osd_limit_tangents IN.obj catmark|loop L  ->  stdout: "p x y z t1x t1y t1z t2x t2y t2z" per
//   vertex, then "f a b c [d]" per level-L face (0-based)
// Build: g++ -std=c++17 -O2 osd_limit_tangents.cpp -losdCPU -o osd_limit_tangents
#include <opensubdiv/far/primvarRefiner.h>
#include <opensubdiv/far/topologyDescriptor.h>
#include <opensubdiv/far/topologyRefinerFactory.h>

#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

using namespace OpenSubdiv;

struct P {
    double v[3];
    void Clear(void* = nullptr) { v[0] = v[1] = v[2] = 0.0; }
    void AddWithWeight(const P& s, double w) { for (int k = 0; k < 3; ++k) v[k] += w * s.v[k]; }
};

int main(int argc, char** argv) {
    if (argc != 4) { std::fprintf(stderr, "usage: %s IN.obj catmark|loop L\n", argv[0]); return 1; }
    std::ifstream in(argv[1]);
    std::vector<double> xyz;
    std::vector<int> counts, idx;
    std::string line;
    while (std::getline(in, line)) {
        std::istringstream ss(line);
        std::string key;
        if (!(ss >> key)) continue;
        if (key == "v") { double a, b, c; ss >> a >> b >> c; xyz.insert(xyz.end(), {a, b, c}); }
        if (key == "f") {
            std::string tok; int n = 0;
            while (ss >> tok) { idx.push_back(std::stoi(tok.substr(0, tok.find('/'))) - 1); ++n; }
            counts.push_back(n);
        }
    }
    Sdc::SchemeType scheme = std::string(argv[2]) == "loop" ? Sdc::SCHEME_LOOP : Sdc::SCHEME_CATMARK;
    int level = std::atoi(argv[3]);
    Sdc::Options opts;
    opts.SetVtxBoundaryInterpolation(Sdc::Options::VTX_BOUNDARY_EDGE_ONLY);
    Far::TopologyDescriptor desc;
    desc.numVertices = (int)xyz.size() / 3;
    desc.numFaces = (int)counts.size();
    desc.numVertsPerFace = counts.data();
    desc.vertIndicesPerFace = idx.data();
    typedef Far::TopologyRefinerFactory<Far::TopologyDescriptor> F;
    Far::TopologyRefiner* r = F::Create(desc, F::Options(scheme, opts));
    Far::TopologyRefiner::UniformOptions uo(level);
    uo.fullTopologyInLastLevel = true;
    r->RefineUniform(uo);
    std::vector<P> buf(r->GetNumVerticesTotal());
    for (int i = 0; i < desc.numVertices; ++i) for (int k = 0; k < 3; ++k) buf[i].v[k] = xyz[3 * i + k];
    Far::PrimvarRefinerReal<double> pr(*r);
    P* src = buf.data();
    for (int l = 1; l <= level; ++l) {
        P* dst = src + r->GetLevel(l - 1).GetNumVertices();
        pr.Interpolate(l, src, dst);
        src = dst;
    }
    int n = r->GetLevel(level).GetNumVertices();
    std::vector<P> pos(n), t1(n), t2(n);
    pr.Limit(src, pos, t1, t2);
    for (int i = 0; i < n; ++i)
        std::printf("p %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n", pos[i].v[0], pos[i].v[1],
                    pos[i].v[2], t1[i].v[0], t1[i].v[1], t1[i].v[2], t2[i].v[0], t2[i].v[1], t2[i].v[2]);
    const Far::TopologyLevel& last = r->GetLevel(level);
    for (int f = 0; f < last.GetNumFaces(); ++f) {
        Far::ConstIndexArray fv = last.GetFaceVertices(f);
        std::printf("f");
        for (int j = 0; j < fv.size(); ++j) std::printf(" %d", fv[j]);
        std::printf("\n");
    }
    delete r;
    return 0;
}
