/* The log categories of every FMU of the framework, for the XML (fmu_describe.c) and the binary
 * (fmu_fmi2.c) from one list: X(enumerator, name, description). The FMU filters its messages by
 * the categories the importer enables with fmi2SetDebugLogging (all at instantiation; logAll
 * enables all); messages of status OK (events) appear only with debug logging on. */
#ifndef FMU_CATEGORIES_H
#define FMU_CATEGORIES_H

#define FMU_LOG_CATEGORIES(X)                                                                       \
    X(CATEGORY_EVENTS, "logEvents", "time events handled (with debug logging on)")                  \
    X(CATEGORY_WARNING, "logStatusWarning", "why a call returned fmi2Warning")                      \
    X(CATEGORY_DISCARD, "logStatusDiscard", "why a call returned fmi2Discard (a step the solver could not make)") \
    X(CATEGORY_ERROR, "logStatusError", "why a call returned fmi2Error (refused call, argument or parameter)") \
    X(CATEGORY_ALL, "logAll", "all of the above")

#endif
