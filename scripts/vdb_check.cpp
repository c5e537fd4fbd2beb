// OpenVDB's own level-set checks (tools::checkLevelSet) on every float grid of a file.
#include <openvdb/openvdb.h>
#include <openvdb/tools/Diagnostics.h>
#include <iostream>
int main(int argc, char** argv) {
    if (argc < 2) { std::cerr << "usage: vdb_check FILE.vdb\n"; return 2; }
    openvdb::initialize();
    openvdb::io::File file(argv[1]);
    file.open();
    int bad = 0;
    for (auto it = file.beginName(); it != file.endName(); ++it) {
        auto base = file.readGrid(it.gridName());
        auto grid = openvdb::gridPtrCast<openvdb::FloatGrid>(base);
        if (!grid) continue;
        std::string msg = openvdb::tools::checkLevelSet(*grid, 9);
        std::cout << it.gridName() << "\t" << (msg.empty() ? "ok" : msg) << "\n";
        if (!msg.empty()) bad = 1;
    }
    file.close();
    return bad;
}
