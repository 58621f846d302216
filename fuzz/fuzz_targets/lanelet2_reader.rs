#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| parkdiffusion_fuzz::lanelet2_reader(data));
