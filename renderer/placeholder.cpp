// placeholder so the library has a source while it is written
namespace loom::render {}
