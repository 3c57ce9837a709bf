// The entry point of each service of the loop (its main.cpp): hfv-<name>'s main() calls it (entry_main.cpp), and
// hfv-inproc calls them all, one thread each, in one process.
#pragma once

namespace hfv::services {

int SimMain(int argc, char** argv);
int CameraMain(int argc, char** argv);
int ForceMain(int argc, char** argv);
int ControllerMain(int argc, char** argv);
int IkMain(int argc, char** argv);
int SupervisorMain(int argc, char** argv);
int EcmMain(int argc, char** argv);
int EvaluateMain(int argc, char** argv);
int RecordMain(int argc, char** argv);

}  // namespace hfv::services
